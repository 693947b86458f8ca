#!/usr/bin/env python3
"""Two `frmdem bench` commands side by side: run A and B in turn N times,
read each one's stepping-loop seconds (its last line), print the medians and
the median of the pairwise ratios A/B (pairing keeps the ratio meaningful on
a machine whose speed drifts).

Usage: bench/ab.py N "COMMAND_A" "COMMAND_B"
e.g.   bench/ab.py 6 "build/bin/frmdem bench S.xyzr --steps 400 --dt 2e-6 --threads 2" \\
                     "build/bin/frmdem bench S.xyzr --steps 400 --dt 2e-6 --threads 1"
"""
import re
import statistics
import subprocess
import sys


def seconds_in(out, cmd):
    m = re.search(r"steps, ([0-9.]+) s,", out)
    if not m:
        sys.exit(f"no 'N steps, S s,' line in the output of: {cmd}")
    return float(m.group(1))


def loop_seconds(cmd):
    return seconds_in(subprocess.run(cmd, shell=True, capture_output=True, text=True, check=True).stdout, cmd)


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    n, a, b = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    ta, tb = [], []
    for _ in range(n):
        ta.append(loop_seconds(a))
        tb.append(loop_seconds(b))
        print(f"{ta[-1]:.3f} s  {tb[-1]:.3f} s  {ta[-1] / tb[-1]:.3f}", flush=True)
    r = [x / y for x, y in zip(ta, tb)]
    print(f"A median {statistics.median(ta):.3f} s, B median {statistics.median(tb):.3f} s, "
          f"ratio A/B median {statistics.median(r):.3f} (min {min(r):.3f}, max {max(r):.3f}) over {n} pairs")


if __name__ == "__main__":
    main()
