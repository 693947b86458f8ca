#!/usr/bin/python3
"""Contact force chains on the central longitudinal section, from the
force-chain frames of runs (the paper's Fig. 17), side by side, with their
counts per frame.

Usage:
  tools/force_chain_plot.py RUN [RUN ...] --out FIG.png [--strains 5,10,20,30]
                            [--slab T] [--labels A,B] [--csv STATS.csv]
  tools/force_chain_plot.py --check RUN

Runs need `output.force_chains: true` (docs/user-guide.md, "Force chains and
the section"). Plot: for each run (a row) and each axial strain asked (a
column), the frame of `force_chains.pvd` nearest to that strain of the shear
stage; drawn are the particle-particle contacts whose two centres both lie
within T of the plane y = y_axis through the specimen's axis (T default: the
first shear frame's mean particle radius, for every frame), projected on x-z, line width proportional to
the normal force (one scale for the figure), strong contacts (normal force
above the frame's mean over all pair contacts) in black, the others in grey.
The axis is the middle of the first shear frame's particle x-y extent.

--csv: one row per run and shear frame: axial strain, particles, pair and
wall contacts, strong pair contacts, mean pair normal force, the
coordination number 2 C / N over all particles, the same counts in the slab,
and the strong contacts' fabric <n_z^2> (1/3 isotropic, 1 all vertical);
and the contacts above one fixed force for the whole run (--fixed, N; default
the first shear frame's mean), since a frame's own mean falls as fragments
multiply and "strong" then takes in more contacts.

--check RUN: for every frame of force_chains.pvd (two at one time are
matched with timeseries.csv's two rows there, in order), the numbers of pair
lines, wall lines and particles must equal `contacts`, (the first)
`wall_contacts` and `particles` of timeseries.csv's row (counted by the C++
code as it ran); every `strong` flag (pair and wall lines) must be
`normal_force > mean_pair_normal_force`, that mean the pair lines' mean (to
1e-12); pair lines must join particles, wall line k end on point N + k, and
the first N points be particles_N.vtp's positions exactly. Exits 1 otherwise
(ctest VtkRun.ForceChainPlotToolAgreesWithTheTimeseries).
Reads frmdem's VTK XML with numpy only (section_plot.read_vtk_xml).
"""
import argparse
import csv
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from section_plot import read_vtk_xml, strain_at  # noqa: E402


def chain_frames(run, every=False):
    """[(time, file)] of force_chains.pvd; every=False keeps one frame per time."""
    p = run / "force_chains.pvd"
    if not p.exists():
        raise SystemExit(f"{run}: no force_chains.pvd (run with output.force_chains: true)")
    root = ET.parse(p).getroot()
    frames = [(float(d.get("timestep")), run / d.get("file")) for d in root.iter("DataSet")]
    if every:
        return frames
    # A stage's last frame and the next stage's first share a time (the same
    # state): keep the later one, the next stage's.
    seen = {}
    for t, f in frames:
        seen[t] = f
    return sorted(seen.items())


def particles_file(chain_file):
    return chain_file.parent / chain_file.name.replace("force_chains_", "particles_")


def load(chain_file):
    """Lines of one frame: endpoints (L, 2, 3), kind, normal and tangential force, strong, mean; particle count."""
    a, root = read_vtk_xml(chain_file)
    conn = a["Lines/connectivity"].astype(np.int64)
    offs = a["Lines/offsets"].astype(np.int64)
    if len(offs) and not np.array_equal(offs, 2 * np.arange(1, len(offs) + 1)):
        raise ValueError(f"{chain_file}: a line cell without exactly two points")
    pts = a["Points"]
    ends = pts[conn.reshape(-1, 2)]
    pd = root.find("PolyData").find("Piece")
    n_points = int(pd.get("NumberOfPoints"))
    kind = a["kind"].astype(np.int64)
    n_particles = n_points - int((kind == 1).sum())
    return dict(ends=ends, pts=pts, conn=conn, kind=kind, fn=a["normal_force"].astype(float),
                ft=a["tangential_force"].astype(float),
                strong=a["strong"].astype(np.int64), mean=float(a["mean_pair_normal_force"][0]),
                n_particles=n_particles)


def stats(f, plane_y, slab, fixed=None):
    pair = f["kind"] == 0
    fn = f["fn"][pair]
    ends = f["ends"][pair]
    strong = fn > f["mean"]
    in_slab = (np.abs(ends[:, 0, 1] - plane_y) < slab) & (np.abs(ends[:, 1, 1] - plane_y) < slab)
    d = ends[:, 1] - ends[:, 0]
    nz2 = (d[:, 2] ** 2) / np.maximum((d ** 2).sum(axis=1), 1e-300)
    n = f["n_particles"]
    return dict(particles=n, pair_contacts=int(pair.sum()), wall_contacts=int((~pair).sum()),
                strong=int(strong.sum()), mean_normal_force=f["mean"],
                coordination=2.0 * pair.sum() / max(n, 1),
                slab_contacts=int(in_slab.sum()), slab_strong=int((in_slab & strong).sum()),
                strong_fabric_nz2=float(nz2[strong].mean()) if strong.any() else float("nan"),
                **({} if fixed is None else dict(
                    fixed_threshold=fixed, above_fixed=int((fn > fixed).sum()),
                    slab_above_fixed=int((in_slab & (fn > fixed)).sum()))))


def check(run):
    # By position: a boundary named "wall" repeats the header "wall_contacts";
    # the first one is the total over the boundaries.
    reader = csv.reader(open(run / "timeseries.csv"))
    head = next(reader)
    it, ip, ic, iw = (head.index(c) for c in ("time", "particles", "contacts", "wall_contacts"))
    rows = {}  # time -> rows in file order (two stages can write at one time)
    for r in reader:
        rows.setdefault(float(r[it]), []).append(dict(particles=r[ip], contacts=r[ic], wall_contacts=r[iw]))
    times = np.array(sorted(rows))
    bad = 0
    n = 0
    for t, fpath in chain_frames(run, every=True):
        f = load(fpath)
        k = int(np.argmin(np.abs(times - t)))
        if abs(times[k] - t) > 1e-9 * max(1.0, abs(t)) or not rows[times[k]]:
            print(f"{fpath.name}: no timeseries row left at t = {t}")
            return 1
        r = rows[times[k]].pop(0)  # the k-th frame at a time is the k-th row there
        pair = f["kind"] == 0
        np_, nw = int(pair.sum()), int((~pair).sum())
        fn = f["fn"][pair]
        mean = fn.mean() if np_ else 0.0
        npart = f["n_particles"]
        ends = f["conn"].reshape(-1, 2)
        problems = []
        if (np_, nw, npart) != (int(r["contacts"]), int(r["wall_contacts"]), int(r["particles"])):
            problems.append(f"{np_} pair lines, {nw} wall lines, {npart} particles; timeseries "
                            f"{r['contacts']}, {r['wall_contacts']}, {r['particles']}")
        if not np.array_equal(f["strong"] == 1, f["fn"] > f["mean"]):
            problems.append("a strong flag is not normal_force > mean_pair_normal_force")
        if abs(mean - f["mean"]) > 1e-12 * max(abs(mean), 1e-300):
            problems.append(f"mean {f['mean']:.17g}, the pair lines' {mean:.17g}")
        # Points: the particles in order, then one surface point per wall line.
        if np_ and not (ends[pair] < npart).all():
            problems.append("a pair line ends past the particles")
        if nw and not np.array_equal(ends[~pair][:, 1], npart + np.arange(nw)):
            problems.append("wall lines do not end on their own points in order")
        pf = particles_file(fpath)
        if pf.exists():
            pts = read_vtk_xml(pf)[0]["Points"]
            if not np.array_equal(pts, f["pts"][:npart]):
                problems.append(f"the first {npart} points are not {pf.name}'s particles")
        if problems:
            bad += 1
            print(f"{fpath.name}: " + "; ".join(problems))
        n += 1
    if n == 0:
        print(f"{run}: no force-chain frame")
        return 1
    print(f"checked {n} frames: {n - bad} agree with timeseries.csv, their particle frames and their own strong flags")
    return 0 if bad == 0 else 1


def shear_frames(run):
    eps, t_shear = strain_at(run)
    fr = [(t, f) for t, f in chain_frames(run) if t >= t_shear]
    if not fr:
        raise SystemExit(f"{run}: no force-chain frame in the shear stage")
    first, _ = read_vtk_xml(particles_file(fr[0][1]))
    pts = first["Points"]
    axis_x = 0.5 * (pts[:, 0].min() + pts[:, 0].max())
    plane_y = 0.5 * (pts[:, 1].min() + pts[:, 1].max())
    return fr, eps, axis_x, plane_y, float(first["radius"].mean())


def write_csv(runs, labels, path, slab, fixed):
    with open(path, "w", newline="") as out:
        w = None
        for run, label in zip(runs, labels):
            fr, eps, _, plane_y, rmean = shear_frames(run)
            # One force for every frame of the run: the first shear frame's mean
            # unless given (a frame's own mean falls as fragments multiply).
            ref = fixed or load(fr[0][1])["mean"]
            for t, fpath in fr:
                s = stats(load(fpath), plane_y, slab or rmean, ref)
                row = dict(run=label, time=t, axial_strain=eps(t), **s)
                if w is None:
                    w = csv.DictWriter(out, fieldnames=list(row))
                    w.writeheader()
                w.writerow(row)
    print(f"wrote {path}")


def plot(runs, labels, strains, out, slab):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    panels = []
    for run in runs:
        fr, eps, axis_x, plane_y, rmean = shear_frames(run)
        row = []
        for target in strains:
            t, fpath = min(fr, key=lambda tf: abs(eps(tf[0]) - target))
            f = load(fpath)
            T = slab or rmean
            pair = f["kind"] == 0
            ends = f["ends"][pair]
            fn = f["fn"][pair]
            keep = (np.abs(ends[:, 0, 1] - plane_y) < T) & (np.abs(ends[:, 1, 1] - plane_y) < T)
            row.append(dict(seg=ends[keep][:, :, [0, 2]] - [axis_x, 0.0], fn=fn[keep], strong=fn[keep] > f["mean"],
                            eps=eps(t), s=stats(f, plane_y, T)))
        panels.append(row)
    fmax = max((p["fn"].max() for row in panels for p in row if len(p["fn"])), default=1.0)
    fig, axes = plt.subplots(len(runs), len(strains), figsize=(2.4 * len(strains) + 0.5, 4.6 * len(runs)),
                             squeeze=False, constrained_layout=True)
    for r, row in enumerate(panels):
        for c, p in enumerate(row):
            ax = axes[r][c]
            for sel, colour in ((~p["strong"], "0.65"), (p["strong"], "k")):
                lc = LineCollection(p["seg"][sel] * 1e3, linewidths=0.2 + 3.0 * p["fn"][sel] / fmax, colors=colour)
                ax.add_collection(lc)
            ax.autoscale()
            ax.set_aspect("equal")
            s = p["s"]
            ax.set_title(f"{labels[r]}, {100 * p['eps']:.1f} %\nslab: {s['slab_strong']} strong / "
                         f"{s['slab_contacts']} contacts", fontsize=8)
            if c == 0:
                ax.set_ylabel("z (mm)")
            ax.set_xlabel("x - axis (mm)")
    fig.suptitle(f"pair contacts within the central slab; width ~ normal force (largest {fmax:.3g} N); "
                 "black: above the frame's mean", fontsize=9)
    fig.savefig(out, dpi=80)
    print(f"wrote {out}: {len(runs)} runs x {len(strains)} strains, largest normal force {fmax:.3g} N")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="*", type=Path)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--csv", type=Path)
    ap.add_argument("--strains", default="5,10,20,30", help="axial strains in percent, comma-separated")
    ap.add_argument("--labels", help="one label per run, comma-separated (default: folder names)")
    ap.add_argument("--slab", type=float, default=0.0, help="half-thickness T of the slab in m (0: mean radius)")
    ap.add_argument("--fixed", type=float, default=0.0,
                    help="--csv: also count contacts above this normal force in N (0: the first shear frame's mean)")
    ap.add_argument("--check", type=Path, metavar="RUN")
    a = ap.parse_args()
    if a.check:
        sys.exit(check(a.check))
    if not a.runs or not (a.out or a.csv):
        ap.error("give run folders and --out and/or --csv, or --check RUN")
    labels = a.labels.split(",") if a.labels else [r.name for r in a.runs]
    if len(labels) != len(a.runs):
        ap.error("--labels needs one label per run")
    if a.csv:
        write_csv(a.runs, labels, a.csv, a.slab, a.fixed)
    if a.out:
        plot(a.runs, labels, [float(s) / 100 for s in a.strains.split(",")], a.out, a.slab)


if __name__ == "__main__":
    main()
