#!/usr/bin/env python3
"""What two threads can give on this machine: one `frmdem bench` on one
thread alone (pinned to CPU 0), two of them at once (one on each CPU: no
sharing of work, so no threading overhead), and the same bench on two
threads, N rounds in turn. Prints the medians and the per-round ratios:

  pair  = 2 x alone / at-once   (the throughput two independent runs reach)
  2T    = alone / two-threads   (frmdem's speed-up)
  share = 2T / pair               (of what two independent runs reach, per round)

If `pair` is well under 2, the two CPUs share something (a physical core,
memory bandwidth, a host neighbour) and the two-thread speed-up cannot pass
it by much.

Usage: bench/ceiling.py N "BENCH_COMMAND_WITHOUT_--threads"
e.g.   bench/ceiling.py 7 "build/bin/frmdem bench ../shared/bench/cylinder30k.xyzr --steps 1000 --dt 2e-6"
"""
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ab import loop_seconds, seconds_in  # noqa: E402


def at_once(cmd):
    procs = [subprocess.Popen(f"taskset -c {c} {cmd} --threads 1", shell=True, stdout=subprocess.PIPE, text=True)
             for c in (0, 1)]
    outs = [p.communicate()[0] for p in procs]
    if any(p.returncode for p in procs):
        sys.exit(f"failed: {cmd}")
    return [seconds_in(o, cmd) for o in outs]


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    n, cmd = int(sys.argv[1]), sys.argv[2]
    alone, pair_t, two, pair_r, two_r, share = [], [], [], [], [], []
    for _ in range(n):
        alone.append(loop_seconds(f"taskset -c 0 {cmd} --threads 1"))
        both = at_once(cmd)
        pair_t.append(max(both))
        two.append(loop_seconds(f"{cmd} --threads 2"))
        pair_r.append(2 * alone[-1] / statistics.mean(both))
        two_r.append(alone[-1] / two[-1])
        share.append(two_r[-1] / pair_r[-1])
        print(f"alone {alone[-1]:.3f} s  at once {both[0]:.3f} / {both[1]:.3f} s  two threads {two[-1]:.3f} s  "
              f"pair {pair_r[-1]:.3f}  2T {two_r[-1]:.3f}  share {share[-1]:.3f}", flush=True)
    print(f"medians over {n} rounds: alone {statistics.median(alone):.3f} s, at once (slower) "
          f"{statistics.median(pair_t):.3f} s, two threads {statistics.median(two):.3f} s; "
          f"pair {statistics.median(pair_r):.3f} (min {min(pair_r):.3f}, max {max(pair_r):.3f}), "
          f"2T {statistics.median(two_r):.3f} (min {min(two_r):.3f}, max {max(two_r):.3f}), "
          f"share {statistics.median(share):.3f} (min {min(share):.3f}, max {max(share):.3f})")


if __name__ == "__main__":
    main()
