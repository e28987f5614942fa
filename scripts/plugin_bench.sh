#!/usr/bin/env bash
# Per-frame cost of an external-process stage (issue 16 §2): the same drape (baseline, shorts on the
# walk resampled to 240 fps: 305 frames) without a plugin, with an echo plugin (the protocol alone:
# it answers each frame with the points it got) on 1 and 2 workers, and with samples/plugins/smooth.py.
# Prints ms per frame over the whole run (best of 3) and the difference to no plugin.
#   bash scripts/plugin_bench.sh [DRAPE] [PYTHON]
set -euo pipefail
cd "$(dirname "$0")/.."
DRAPE=${1:-target/release/drape}
PY=${2:-$PWD/.venv/bin/python}
T=$(mktemp -d); trap 'rm -rf "$T"' EXIT
cat > "$T/echo.py" <<PYEOF
import sys; sys.path.insert(0, "$PWD/samples/plugins")
import drape_plugin
for seq, frame in drape_plugin.frames():
    frame.answer(frame.garment)
PYEOF
graph() { # name, process stanza
  printf 'version = 1\n[[stages]]\nkind = "pose"\n[[stages]]\nkind = "skin"\n%s\n[[stages]]\nkind = "post"\n' "$2" > "$T/$1.toml"
}
proc() { printf '[[stages]]\nkind = "process"\nname = "p"\ncommand = ["%s", "%s"%s]\nworkers = %s\n' "$PY" "$1" "$2" "$3"; }
graph none ""
graph echo1 "$(proc "$T/echo.py" "" 1)"
graph echo2 "$(proc "$T/echo.py" "" 2)"
graph smooth "$(proc "$PWD/samples/plugins/smooth.py" ', "--strength", "0.5"' 1)"
best() {
  local b=999999
  for _ in 1 2 3; do
    local s e
    s=$(date +%s%N)
    "$DRAPE" run --quiet --config "$T/$1.toml" --garment shorts --motion samples/motions/humanoid3d_walk.txt --fps 240 --out "$T/o.pc2"
    e=$(date +%s%N)
    local ms=$(( (e - s) / 1000000 ))
    (( ms < b )) && b=$ms
  done
  echo $b
}
printf '%-34s %10s %10s %12s\n' "graph" "total ms" "ms/frame" "+ms/frame"
base=""
for g in none echo1 echo2 smooth; do
  ms=$(best $g)
  base=${base:-$ms}
  "$DRAPE" run --quiet --config "$T/$g.toml" --garment shorts --motion samples/motions/humanoid3d_walk.txt --fps 240 --out "$T/n.pc2"
  n=$(python3 -c "import struct;print(struct.unpack('<i',open('$T/n.pc2','rb').read(32)[28:32])[0])")
  awk -v g="$g" -v ms="$ms" -v b="$base" -v n="$n" 'BEGIN{printf "%-34s %10d %10.2f %12.2f\n", g" ("n" frames)", ms, ms/n, (ms-b)/n}'
done
echo "CPU: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(nproc) cores; AVX-512: $(grep -q avx512f /proc/cpuinfo && echo yes || echo no)"
