#!/usr/bin/python3
"""Stress ratio and volumetric strain against axial strain for triaxial run folders.

Usage: tools/plot_triaxial.py OUT.png RUN_DIR[=LABEL] [RUN_DIR[=LABEL] ...]
Reads each RUN_DIR/timeseries.csv (rows of the stage that has an axial strain
rate, i.e. the shear) and RUN_DIR/summary.json. Uses Debian's python3-matplotlib.
"""
import csv
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def shear_rows(run):
    summary = json.loads((run / "summary.json").read_text())
    stage = summary.get("specimen", {}).get("shear_stage")
    rows = [r for r in csv.DictReader(open(run / "timeseries.csv")) if r["stage"] == stage]
    return summary, rows


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    out = Path(sys.argv[1])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for arg in sys.argv[2:]:
        path, _, label = arg.partition("=")
        summary, rows = shear_rows(Path(path))
        label = label or Path(path).name
        ea = [100 * float(r["axial_strain"]) for r in rows]
        ratio = [float(r["stress_ratio"]) for r in rows]
        ev = [100 * float(r["volumetric_strain"]) for r in rows]
        ax1.plot(ea, ratio, label=label, lw=1)
        ax2.plot(ea, ev, label=label, lw=1)
    ax1.set_xlabel("axial strain (%)")
    ax1.set_ylabel("deviatoric stress ratio (σ1 − σ3)/σ3")
    ax2.set_xlabel("axial strain (%)")
    ax2.set_ylabel("volumetric strain (%) (compression +)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
