#!/usr/bin/python3
"""Which originals broke, by size class, and how fine each generation got,
from a breakage run's events.csv and packing.csv.

Usage:
  tools/broken_by_size.py RUN [RUN ...] [--edges 1,1.5,2,2.5] (mm)

For each run: the originals at the start of the shear (those left at the end,
generation 0 in packing.csv, and the parents of the shear's generation-0
breakage events; radii do not change in the shear) per diameter class, how
many of them broke in the shear (removals as engulfed are not breakage),
the broken originals' share of those originals' solid volume, and per
generation the parents' and smallest daughters' median diameters. Exits 1 if
the originals left in packing.csv are not the last `unbroken_originals` of
timeseries.csv (counted by the C++ code as the run went).
"""
import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np



def report(run, edges):
    rows = [r for r in csv.reader(line for line in open(run / "packing.csv") if not line.startswith("#"))]
    head, rows = rows[0], rows[1:]
    ir, ig = head.index("radius"), head.index("generation")
    left_d = np.array([2e3 * float(r[ir]) for r in rows if int(r[ig]) == 0])
    summary = json.loads((run / "summary.json").read_text()) if (run / "summary.json").exists() else {}
    stage = summary.get("specimen", {}).get("shear_stage", "shear")
    events = [e for e in csv.DictReader(open(run / "events.csv"))
              if e["criterion"] != "engulfed" and int(e["daughters"]) > 0 and e["stage"] == stage]
    gen = np.array([int(e["generation"]) for e in events], dtype=int)
    parent = np.array([2e3 * float(e["parent_radius"]) for e in events])
    smallest = np.array([2e3 * float(e["min_daughter_radius"]) for e in events])
    broken = parent[gen == 0]
    d0 = np.concatenate([left_d, broken])
    last = None
    for r in csv.DictReader(open(run / "timeseries.csv")):
        last = r
    print(f"{run}: {len(d0)} originals at the start of the shear, {len(broken)} broke in the shear, "
          f"{len(left_d)} left (timeseries: {last['unbroken_originals']}); broken share of their volume "
          f"{100 * (broken ** 3).sum() / max((d0 ** 3).sum(), 1e-300):.1f} %")
    bounds = [0.0] + edges + [np.inf]
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        n = int(((d0 >= lo) & (d0 < hi)).sum())
        if n == 0:
            continue
        b = int(((broken >= lo) & (broken < hi)).sum())
        print(f"  d in [{lo:g}, {hi:g}) mm: {n} originals, {b} broke ({100 * b / n:.0f} %)")
    for g in sorted(set(gen.tolist())):
        s = gen == g
        print(f"  generation {g}: {int(s.sum())} events, parent d median {np.median(parent[s]):.3f} mm, "
              f"smallest daughter d median {np.median(smallest[s]):.3f} mm")
    return len(left_d) == int(last["unbroken_originals"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--edges", default="1,1.5,2,2.5", help="class edges in mm, comma-separated")
    a = ap.parse_args()
    edges = [float(x) for x in a.edges.split(",")]
    ok = all([report(r, edges) for r in a.runs])
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
