#!/usr/bin/env bash
# Runs one campaign run file at several theta_0, one after the other, one
# thread each, for calibrating the max_contact_force criterion
# (docs/validation.md, "Calibrating theta_0").
# Usage: tools/theta0_sweep.sh RUN_YAML OUT_DIR THETA_DEG...
#   e.g. tools/theta0_sweep.sh runs/paper_campaign/runs/expansion_50kPa/run.yaml runs/calib 3.0 2.6
# Writes OUT_DIR/<run name>_t<theta>/ (a run folder) per value; skips values
# already completed; prints originals broken, fragments, events and B_r.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
src=$1 out=$2
shift 2
grep -q 'theta_0:' "$src" || { echo "error: $src has no theta_0" >&2; exit 2; }
mkdir -p "$out"
base=$(sed -n 's/^name: *//p' "$src" | head -1)
for th in "$@"; do
  name=${base}_t${th}
  if [ ! -f "$out/$name/summary.json" ] || ! grep -q '"status": "completed"' "$out/$name/summary.json"; then
    sed -e "s/theta_0: [0-9.]* deg/theta_0: ${th} deg/" -e "s/^name: .*/name: ${name}/" "$src" > "$out/$name.yaml"
    "$here/build/bin/frmdem" run "$out/$name.yaml" --out "$out/$name" --threads 1 --quiet > "$out/$name.out" 2>&1 || true
  fi
  /usr/bin/python3 - "$out/$name" "$th" <<'PY'
import csv, json, os, sys
d = sys.argv[1]
s = json.load(open(os.path.join(d, "summary.json")))
b = s.get("breakage", {})
rows = list(csv.DictReader(open(os.path.join(d, "gsd", "index.csv"))))
n0 = int(rows[0]["unbroken_originals"])  # frame 0: the reference grading
print(f"theta_0 {sys.argv[2]} deg: status {s['status']}, originals broken {n0 - b.get('unbroken_originals', n0)} "
      f"of {n0}, fragments {b.get('fragments')}, events {b.get('events')}, "
      f"B_r {s.get('grading', {}).get('relative_breakage', float('nan')):.5f}, wall {s['wall_seconds']:.0f} s")
PY
done
