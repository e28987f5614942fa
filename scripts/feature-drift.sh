#!/usr/bin/env bash
# Checks that the packages a command may select alone resolve the same features as the whole
# workspace for every crate in burn's dependency tree (hack/Cargo.toml says why); a difference there
# means that command compiles burn again. Prints the differences and exits 1 if there are any.
set -euo pipefail
cd "$(dirname "$0")/.."
tree() { cargo tree "$@" -f '{p} {f}' --prefix none | grep -v '(\*)' | sort -u; }
closure=$(mktemp); ws=$(mktemp); sel=$(mktemp)
trap 'rm -f "$closure" "$ws" "$sel"' EXIT
cargo tree -p drape-model -e normal,build -f '{p}' --prefix none | sed 's/ (\*)//; s/ (proc-macro)//' \
  | grep -v '^drape' | sort -u > "$closure"
tree --workspace -e normal,build,dev | grep -Ff "$closure" > "$ws"
status=0
# `cargo build -p P` (no dev-dependencies) and `cargo test|bench -p P` (with them).
for p in drape drape-model drape-stages drape-python; do
  for edges in normal,build normal,build,dev; do
  tree -p "$p" -e "$edges" | grep -Ff "$closure" > "$sel"
  if ! d=$(diff "$sel" "$ws"); then
    echo "features of burn's tree differ between -p $p -e $edges (<) and --workspace (>):"
    echo "$d" | grep '^[<>]'
    status=1
  fi
  done
done
[ "$status" = 0 ] && echo "burn's dependency tree resolves the same features for every package"
exit "$status"
