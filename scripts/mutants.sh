#!/usr/bin/env bash
# Mutation testing (issue 22): does each crate's test suite catch a deliberately broken line?
#   bash scripts/mutants.sh drape-pipeline            # one crate, every mutant (slow: minutes to hours)
#   bash scripts/mutants.sh drape-body --file body/src/uv/raster.rs
#   bash scripts/mutants.sh --in-diff                 # only the lines a change touches (before it lands)
# Results in mutants.out/ (caught.txt, missed.txt, timeout.txt, unviable.txt); the score is
# caught / (caught + missed). Not in CI: a crate takes longer than CI's budget. Config: .cargo/mutants.toml.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v cargo-mutants >/dev/null || cargo install cargo-mutants --locked
if [ "${1:-}" = "--in-diff" ]; then
    shift
    git diff HEAD > /tmp/drape-mutants.diff
    exec nice cargo mutants --in-diff /tmp/drape-mutants.diff --jobs 1 "$@"
fi
crate="${1:?usage: mutants.sh CRATE [cargo-mutants options] | --in-diff}"
shift
nice cargo mutants -p "$crate" --jobs 1 "$@"
for f in caught missed timeout unviable; do
    printf '%-9s %s\n' "$f" "$(wc -l < mutants.out/$f.txt 2>/dev/null || echo 0)"
done
