#!/usr/bin/env python3
"""Do two frmdem builds give the same run outputs, bit for bit?

Runs each example with both executables and compares timeseries.csv,
events.csv, the grading files and packing.csv byte for byte, and
summary.json with its timing fields left out (wall seconds, speeds,
the `timing` block). A change meant to leave behaviour alone (a
refactor) must pass this against the build before it.

  bench/same_outputs.py REF/build/bin/frmdem build/bin/frmdem
  bench/same_outputs.py OLD NEW --examples examples/crush_single.yaml --threads 1

The reference build of an earlier commit:
  git worktree add ../ref <commit> && (cd ../ref && scripts/setup.sh)
Exit status 0 when every example matches, 1 otherwise.
"""
import argparse
import filecmp
import json
import pathlib
import subprocess
import sys
import tempfile

EXAMPLES = ["examples/triaxial_quick.yaml", "examples/crush_single.yaml",
            "examples/triaxial_quick_expansion.yaml"]
FILES = ["timeseries.csv", "events.csv", "packing.csv", "gsd/index.csv", "gsd/generations.csv"]
# Fields of summary.json that measure the machine, not the run.
TIMING = {"wall_seconds", "particle_steps_per_second", "timing"}


def strip_timing(value):
    if isinstance(value, dict):
        return {k: strip_timing(v) for k, v in value.items() if k not in TIMING}
    if isinstance(value, list):
        return [strip_timing(v) for v in value]
    return value


def run(exe, example, out, threads):
    cmd = [exe, "run", example, "--out", str(out), "--quiet", "--threads", str(threads)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")


def compare(a, b):
    """Differences between two run folders, one line each."""
    diffs = []
    for name in FILES + sorted(str(p.relative_to(a)) for p in a.glob("gsd/gsd_*.csv")):
        fa, fb = a / name, b / name
        if fa.exists() != fb.exists():
            diffs.append(f"{name}: only in {'the reference' if fa.exists() else 'the new run'}")
        elif fa.exists() and not filecmp.cmp(fa, fb, shallow=False):
            diffs.append(f"{name}: differs")
    sa = strip_timing(json.loads((a / "summary.json").read_text()))
    sb = strip_timing(json.loads((b / "summary.json").read_text()))
    if sa != sb:
        keys = sorted(k for k in set(sa) | set(sb) if sa.get(k) != sb.get(k))
        diffs.append(f"summary.json: differs in {', '.join(keys)}")
    return diffs


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("reference", help="frmdem executable of the build before the change")
    ap.add_argument("new", help="frmdem executable of the build after it")
    ap.add_argument("--examples", nargs="+", default=EXAMPLES)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    failed = False
    with tempfile.TemporaryDirectory(prefix="frmdem-same-") as tmp:
        for example in args.examples:
            stem = pathlib.Path(example).stem
            a, b = pathlib.Path(tmp, stem + ".ref"), pathlib.Path(tmp, stem + ".new")
            run(args.reference, example, a, args.threads)
            run(args.new, example, b, args.threads)
            diffs = compare(a, b)
            print(f"{example}: {'the same' if not diffs else 'DIFFERENT'}")
            for d in diffs:
                print("  " + d)
            failed |= bool(diffs)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
