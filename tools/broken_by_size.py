#!/usr/bin/python3
"""Which originals broke, by size class, and how fine each generation got,
from a breakage run's events.csv and its first shear frame.

Usage:
  tools/broken_by_size.py RUN [RUN ...] [--edges 1,1.5,2,2.5] (mm)

For each run: the originals (generation-0 particles of the first particle
frame of the shear stage) per diameter class, how many of them broke in the
shear (generation-0 events of events.csv; removals as engulfed are not
breakage), the broken originals' share of the originals' solid volume, and
per generation the parents' and smallest daughters' median diameters. Exits
1 if the originals left (originals - broken) differ from the last
`unbroken_originals` of timeseries.csv, i.e. if this reading of the files is
not the run's own count. Needs `vtk: true` (the particle frames).
"""
import argparse
import csv
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from section_plot import frames, read_vtk_xml, strain_at  # noqa: E402


def report(run, edges):
    _, t_shear = strain_at(run)
    first = [f for t, f in frames(run) if t >= t_shear]
    if not first:
        raise SystemExit(f"{run}: no particle frame in the shear stage")
    a, _ = read_vtk_xml(first[0])
    d0 = 2e3 * a["radius"][a["generation"] == 0] if "generation" in a else 2e3 * a["radius"]
    events = [e for e in csv.DictReader(open(run / "events.csv"))
              if e["criterion"] != "engulfed" and int(e["daughters"]) > 0 and e["stage"] == "shear"]
    gen = np.array([int(e["generation"]) for e in events])
    parent = np.array([2e3 * float(e["parent_radius"]) for e in events])
    smallest = np.array([2e3 * float(e["min_daughter_radius"]) for e in events])
    broken = parent[gen == 0]
    last = None
    for r in csv.DictReader(open(run / "timeseries.csv")):
        last = r
    left = len(d0) - len(broken)
    print(f"{run}: {len(d0)} originals, {len(broken)} broke in the shear, {left} left "
          f"(timeseries: {last['unbroken_originals']}); broken share of the originals' volume "
          f"{100 * (broken ** 3).sum() / (d0 ** 3).sum():.1f} %")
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
    return left == int(last["unbroken_originals"])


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
