#!/usr/bin/env bash
# The whole test suite, from a fresh machine: installs the reference tools the tests use, then checks
# formatting, lints and runs every test in release mode (the numerics are too slow in debug).
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
bash scripts/setup-tools.sh
export PATH="$PWD/.venv/bin:$PWD/node_modules/.bin:$PATH"
echo "== cargo fmt --check"
cargo fmt --all --check
echo "== cargo clippy"
cargo clippy --workspace --all-targets -- -D warnings
# The GPU backend (burn-wgpu) behind drape-model's `wgpu` feature: no GPU on CI, so it is type-checked
# and linted here; its tests run where a Vulkan adapter exists:
#   CUBECL_AUTOTUNE_LEVEL=minimal cargo test -p drape-model --release --features wgpu --test wgpu
# burn-ndarray (`--device ndarray`, the forward bench's comparison column) is behind `ndarray`, off by
# default for build time (notes/build-cost.md); it is linted in the same build.
echo "== cargo clippy (drape-model, wgpu and ndarray features)"
cargo clippy -p drape-model --all-targets --features wgpu,ndarray -- -D warnings
# Every package that links burn resolves the workspace's features for its tree (hack/Cargo.toml), so no
# command compiles burn a second time in one profile.
echo "== feature drift"
bash scripts/feature-drift.sh
echo "== cargo test --release"
cargo test --workspace --release
# The Python module: `pip install .` builds it with maturin in this target folder and profile, with the
# features the test build resolved (python/Cargo.toml pins them), so no crate is compiled again but
# pyo3 and the module itself; then its tests against the binary built above.
echo "== pip install . (the drape Python module) and pytest"
python -m pip install --no-build-isolation --disable-pip-version-check --quiet .
pytest -q tests/python
# The disk the build took (a cold run's target/ once filled CI's disk): reported, so a growth shows.
echo "== target/ holds $(du -sh target | cut -f1); $(df -h . | awk 'NR==2 {print $4}') free"
echo "== test suite done in $(( $(date +%s) - start )) s"
