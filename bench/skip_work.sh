#!/usr/bin/env bash
# What breakage costs a scene that does not break: instruction counts
# (valgrind --tool=callgrind, repeatable on a busy machine) of the stepping
# loop for the same 5000 steps of the quick triaxial specimen (1005 grains,
# consolidated to 100 kPa, then sheared):
#   none      no breakage section (no plugin loaded)
#   far       max_contact_force + expansion loaded, strengths 1e6 x the
#             paper's (no grain near failure)
# and the time step before and after the first fragment of a breakage run.
# Usage: bench/skip_work.sh [OUT_DIR=/tmp/frmdem_skip_work] [FRMDEM=build/bin/frmdem]
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-/tmp/frmdem_skip_work}
frm=$(realpath "${2:-$here/build/bin/frmdem}")
mkdir -p "$out"
cd "$out"

# 1. A consolidated packing (unbreakable generation and consolidation of the quick example).
if [[ ! -f prep/packing.csv ]]; then
  sed -e '/^  - name: shear/,$d' "$here/examples/triaxial_quick.yaml" >prep.yaml
  "$frm" run prep.yaml --out prep --threads 1 --quiet
fi
top=$(awk -F, '$1 ~ /^[0-9]+$/ { z = $4 + $5; if (z > m) m = z } END { printf "%.9g", m }' prep/packing.csv)

# 2. The same scene with and without the breakage plugins.
scene() {  # $1: breakage block or empty
  cat <<YAML
name: skip_work
seed: 7
material: {density: 2790 kg/m^3, shear_modulus: 0.08 GPa, poisson_ratio: 0.3, friction: 0.57, restitution: 0.5}
gravity: [0, 0, 0]
particles: {from: $out/prep/packing.csv}
boundaries:
  - {name: bottom, type: platen, point: [0, 0, 0], normal: [0, 0, 1], friction: 0.2, area_from: wall}
  - {name: top, type: platen, point: [0, 0, $top], normal: [0, 0, -1], friction: 0.2, area_from: wall}
  - {name: wall, type: servo_cylinder, radius: 7 mm, friction: 0.2, height_between: "bottom, top"}
specimen: {bottom: bottom, top: top, lateral: wall}
$1
protocol:
  - name: consolidate
    local_damping: 0.3
    boundaries:
      top: {mode: servo, stress: 100 kPa}
      wall: {mode: servo, stress: 100 kPa}
    stop: {steps: 2000}
    output: {every: 1 ms}
  - name: shear
    inertial_number: 1e-3
    boundaries:
      wall: {mode: servo, stress: 100 kPa}
    stop: {steps: 3000}
    output: {every: 0.25 ms, vtk_every: 10 ms}
output: {vtk: false}
YAML
}
scene "" >none.yaml
scene "breakage:
  criterion: {type: max_contact_force, sigma_lim_0: 500000 GPa, weibull_modulus: 10, d_0: 2 mm, theta_0: 3 deg, d_lim: 1 mm}
  layout: {type: expansion}" >far.yaml

declare -A ir
for v in none far; do
  valgrind --tool=callgrind --callgrind-out-file="$v.callgrind" --toggle-collect='frmdem::Simulation::step()' \
    "$frm" run "$v.yaml" --out "run_$v" --threads 1 --quiet >"$v.valgrind.log" 2>&1
  ir[$v]=$(callgrind_annotate "$v.callgrind" 2>/dev/null | awk '/PROGRAM TOTALS/ { gsub(",", "", $1); print $1 }')
  python3 -c "import json,sys; s=json.load(open('run_$v/summary.json')); assert s['status']=='completed', s['status']; print('$v', s['steps'], 'steps,', s['breakage']['events'] if 'breakage' in s else 'no', 'breakage events')"
done
python3 - "${ir[none]}" "${ir[far]}" <<'PY'
import sys
none, far = int(sys.argv[1]), int(sys.argv[2])
print(f"instructions in Simulation::step: none {none:,}, far from failure {far:,}: "
      f"overhead {100 * (far / none - 1):.2f} %")
PY
echo "per function (far):"
callgrind_annotate --inclusive=no "far.callgrind" 2>/dev/null | grep -E "accumulate_needs|check_breakage|select|find_engulfed|pair_forces|wall_forces" | head -8
