#!/usr/bin/env bash
# Farm timings: one `drape run` of spin (107 frames, trousers, shipped model, with the body, usdc+pc2)
# against the same frames as an OpenJD job of N-frame chunks on two workers (two openjd sessions,
# each half the drape tasks), then the stitch and summary steps.
# usage: bash scripts/farm_bench.sh [WORKDIR]   (CHUNKS="54 27 10" by default; notes/farm.md)
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)
B=$(realpath -m "${1:-$REPO/out/farm-bench}"); mkdir -p "$B"
D=${DRAPE:-$REPO/target/release/drape}; OJ=${OPENJD:-$REPO/.venv/bin/openjd}
cd "$B"
cat > job.toml <<JOB
out = "out"
formats = ["usdc", "pc2"]
garments = ["trousers"]
model = "$REPO/samples/models/trained"
with_body = true
[[motions]]
path = "$REPO/samples/motions/humanoid3d_spin.txt"
name = "spin"
JOB
echo "== single drape run"
rm -rf single; mkdir single
/usr/bin/time -f "single maxrss_kb=%M wall=%e" $D -q run --motion $REPO/samples/motions/humanoid3d_spin.txt --garment trousers --model $REPO/samples/models/trained --with-body --out single/s.usdc --out single/s.pc2 2>&1 | tail -1
for C in ${CHUNKS:-54 27 10}; do
  rm -rf out bundle$C
  $D -q farm openjd job.toml --out bundle$C --chunk-frames $C --drape-command $D
  python3 - $C <<PY > tasks.txt
import sys
C=int(sys.argv[1]); n=107
ch=[f"{a}..{min(a+C,n)}" for a in range(0,n,C)]
import json
half=[ch[0::2], ch[1::2]]
for h in half: print(json.dumps([{"Item":"spin_trousers","Frames":f} for f in h]))
PY
  P="-p JobFile=$B/job.toml -p OutDir=$B/out -p DrapeCommand=$D"
  s=$(date +%s.%N)
  i=0; while read -r tasks; do
    $OJ run bundle$C/template.yaml $P --step Drape --tasks "$tasks" > drape$C.$i.log 2>&1 &
    i=$((i+1))
  done < tasks.txt
  wait
  d=$(date +%s.%N)
  $OJ run bundle$C/template.yaml $P --step Stitch --no-run-dependencies > stitch$C.log 2>&1
  st=$(date +%s.%N)
  $OJ run bundle$C/template.yaml $P --step Summary --no-run-dependencies > summary$C.log 2>&1
  e=$(date +%s.%N)
  echo "chunk $C: $(python3 -c "print(-(-107//$C))") tasks, drape step on 2 workers $(echo "$d - $s" | bc) s, stitch $(echo "$st - $d" | bc) s, summary $(echo "$e - $st" | bc) s, total $(echo "$e - $s" | bc) s"
  grep -h "set-up" drape$C.*.log | sed 's/^[0-9:.]*\s*//' | head -3
  cmp single/s.pc2 out/spin_trousers.pc2 && echo "pc2 identical to the single run"
done
echo "== one task's peak memory and overhead (a 1-frame chunk, then a 54-frame chunk)"
rm -rf out
/usr/bin/time -f "chunk 1 frame maxrss_kb=%M wall=%e" $D chunk job.toml --item spin_trousers --frames 0..1 --chunk-frames 1 2>&1 | grep -E "set-up|maxrss"
/usr/bin/time -f "chunk 54 frames maxrss_kb=%M wall=%e" $D chunk job.toml --item spin_trousers --frames 0..54 --chunk-frames 54 2>&1 | grep -E "set-up|maxrss"
echo "== openjd's own cost: a session of 1 and of 10 no-op tasks"
cat > nop.yaml <<NOP
specificationVersion: jobtemplate-2023-09
name: nop
steps:
  - name: Nop
    parameterSpace:
      taskParameterDefinitions:
        - name: I
          type: INT
          range: "1-10"
    script:
      actions:
        onRun:
          command: "true"
NOP
for tasks in '[{"I": 1}]' '[{"I": 1}, {"I": 2}, {"I": 3}, {"I": 4}, {"I": 5}, {"I": 6}, {"I": 7}, {"I": 8}, {"I": 9}, {"I": 10}]'; do
  s=$(date +%s.%N); $OJ run nop.yaml --tasks "$tasks" > nop.log 2>&1; e=$(date +%s.%N)
  echo "openjd $(echo "$tasks" | grep -o I | wc -l) no-op task(s): $(echo "$e - $s" | bc) s"
done
