#!/usr/bin/env bash
# Side-by-side speed of frmdem and LAMMPS gran/hertz/history on one scene,
# single thread, alternating runs so machine drift hits both alike.
# Usage: bench/vs_lammps.sh SCENE.xyzr DT STEPS [REPEATS=3] [NEIGH=bin] [SKIN=0.0001]
# (SKIN in metres, the same for both codes)
# Needs ../shared/bench (the scenes and LAMMPS inputs) and `apt-get install lammps`.
# FRMDEM_VS=liggghts runs ../shared/bench/liggghts/run.sh instead (`apt-get
# install liggghts`; its own neighbour style, NEIGH ignored).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
scene=$1 dt=$2 steps=$3 repeats=${4:-3} neigh=${5:-bin} skin=${6:-0.0001}
shared=${FRMDEM_SHARED:-$here/../shared}
frm=() lmp=()
for ((k = 0; k < repeats; k++)); do
  f=$("$here/build/bin/frmdem" bench "$scene" --steps "$steps" --dt "$dt" --threads 1 --skin "$skin" | tail -1)
  if [ "${FRMDEM_VS:-lammps}" = liggghts ]; then
    l=$(bash "$shared/bench/liggghts/run.sh" "$scene" "$dt" "$steps" "$skin" | tail -1)
  else
    l=$(bash "$shared/bench/lammps/run.sh" "$scene" "$dt" "$steps" "$skin" "$neigh" | tail -1)
  fi
  echo "  $f"
  echo "  $l"
  frm+=("$(grep -oE '[0-9.e+]+ particle-steps/s' <<<"$f" | cut -d' ' -f1)")
  lmp+=("$(grep -oE '[0-9.e+]+ particle-steps/s' <<<"$l" | cut -d' ' -f1)")
done
python3 - "${frm[*]}" "${lmp[*]}" <<'PY'
import os, statistics, sys
f = [float(x) for x in sys.argv[1].split()]
l = [float(x) for x in sys.argv[2].split()]
r = [a / b for a, b in zip(f, l)]
o = {"lammps": "LAMMPS", "liggghts": "LIGGGHTS"}[os.environ.get("FRMDEM_VS", "lammps")]
print(f"median frmdem {statistics.median(f):.3e}, {o} {statistics.median(l):.3e} particle-steps/s; "
      f"ratio frmdem/{o} median {statistics.median(r):.2f} (min {min(r):.2f}, max {max(r):.2f}) over {len(r)} pairs")
PY
