#!/bin/bash
# A window of a breakage run, for bench/ab.py and bench/ceiling.py: resumes
# the run whose checkpoint is in FOLDER (a copy of it, in a scratch folder)
# for STEPS steps with the binary BIN, and prints
#   window: STEPS steps, S s, (and the run's neighbour builds)
# S is the wall time of the whole resume (loading and the first build
# included: a few tenths of a second). Extra arguments go to `frmdem run`
# (ab.py and ceiling.py append --threads N).
#
# The breakage scene of docs/benchmarks.md: the 1 MPa DFM example stopped at
# step 200 000 (4 minutes on one core; 14 195 particles, breaking), then
#   FRMDEM_STOP_AT_STEP=200000 build/bin/frmdem run examples/triaxial_dfm.yaml --out scene --threads 1
#   bench/window.sh scene examples/triaxial_dfm.yaml 40000 build/bin/frmdem --threads 1
set -euo pipefail
if [ $# -lt 4 ]; then sed -n '2,14p' "$0"; exit 2; fi
src=$1 run=$2 steps=$3 bin=$4
shift 4
[ -f "$src/checkpoint/state.yaml" ] || { echo "window.sh: no checkpoint in $src" >&2; exit 2; }
step0=$(awk '/^step:/ {print $2; exit}' "$src/checkpoint/state.yaml")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cp -a "$src" "$tmp/run"
t0=$(date +%s.%N)
code=0
FRMDEM_STOP_AT_STEP=$((step0 + steps)) "$bin" run "$run" --out "$tmp/run" --resume --quiet "$@" > "$tmp/out.txt" 2>&1 || code=$?
t1=$(date +%s.%N)
# A window ends as SIGTERM would end it (exit 130); a run that ended earlier exits 0.
if [ "$code" -ne 130 ] && [ "$code" -ne 0 ]; then cat "$tmp/out.txt" >&2; exit "$code"; fi
builds=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1])).get('neighbor_builds', '?'))" "$tmp/run/summary.json")
echo "window: $steps steps, $(python3 -c "print(f'{$t1 - $t0:.2f}')") s, from step $step0, $builds neighbour builds in the whole run"
