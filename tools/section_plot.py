#!/usr/bin/python3
"""Displacement and velocity on the central longitudinal section, from the
particle frames of runs (the paper's Figs. 15 and 16), side by side.

Usage:
  tools/section_plot.py RUN [RUN ...] --out FIG.png [--strains 10,20,30]
                        [--spacing H] [--width W] [--labels A,B]
  tools/section_plot.py --check RUN

Plot: for each run (a row) and each axial strain asked (a column), the frame
of `particles.pvd` nearest to that strain of the shear stage is coarse-grained
on the plane y = y_axis through the specimen's axis, exactly as frmdem's
`output.section` does (docs/user-guide.md, "Force chains and the section"):
mass-weighted means with the hat weight max(0, 1 - r/w) in the 3D distance
from each sample, samples at multiples of H from the axis. Colour: |u| in mm
(u = displacement since the start of the shear, one scale for the figure);
arrows: the velocity, normalised per panel. Runs need `vtk: true`; the
section output itself is not needed, so runs that only wrote particles can
be drawn afterwards. The axis is the middle of the first frame's x-y extent.

--check RUN: for every frame that has both vtk/particles_N.vtp and
vtk/section_N.vti, coarse-grain the particles on the .vti's own grid and
compare with what frmdem wrote; exits 1 if any sample differs by more than
1e-9 of the field's largest value. This is how the Python coarse-graining is
tested against the C++ one (ctest ToolsSectionPlotMatchesFrmdem).
Reads frmdem's VTK XML (appended raw data, zlib or none) with numpy only.
"""
import argparse
import csv
import json
import struct
import sys
import zlib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

TYPES = {"Float64": "<f8", "Float32": "<f4", "Int64": "<i8", "Int32": "<i4", "UInt8": "u1", "UInt64": "<u8"}


def read_vtk_xml(path):
    """Arrays of a frmdem .vtp/.vti: {name: ndarray}, plus the XML root."""
    raw = Path(path).read_bytes()
    start = raw.find(b"<AppendedData")
    if start < 0:
        raise ValueError(f"{path}: no appended data (frmdem writes binary appended VTK)")
    underscore = raw.index(b"_", raw.index(b">", start)) + 1
    data = raw[underscore:]
    # The XML before the appended block, with VTKFile closed, is a whole document.
    root = ET.fromstring(raw[:start].decode() + "</VTKFile>")
    compressed = root.get("compressor") is not None
    hdr = "<Q" if root.get("header_type", "UInt32") == "UInt64" else "<I"
    hs = struct.calcsize(hdr)
    arrays = {}
    # Each array also under "Parent/Name" (Lines/connectivity, Verts/connectivity).
    parent_of = {c: par for par in root.iter() for c in par}
    for da in root.iter("DataArray"):
        if da.get("format") != "appended":
            continue
        off = int(da.get("offset"))
        dtype = np.dtype(TYPES[da.get("type")])
        if compressed:
            nb, _, _ = struct.unpack_from("<" + hdr[1] * 3, data, off)
            sizes = struct.unpack_from("<" + hdr[1] * nb, data, off + 3 * hs)
            pos = off + (3 + nb) * hs
            chunks = []
            for s in sizes:
                chunks.append(zlib.decompress(data[pos:pos + s]))
                pos += s
            buf = b"".join(chunks)
        else:
            (n,) = struct.unpack_from(hdr, data, off)
            buf = data[off + hs:off + hs + n]
        a = np.frombuffer(buf, dtype=dtype)
        nc = int(da.get("NumberOfComponents", "1"))
        if nc > 1:
            a = a.reshape(-1, nc)
        name = da.get("Name")
        # Points and the cell arrays share names across sections: keep the first (Points, point data).
        arrays.setdefault(name, a)
        arrays[f"{parent_of[da].tag}/{name}"] = a
    return arrays, root


def coarse_grain(pts, rad, disp, vel, x0, z0, nx, nz, h, w, plane_y):
    """frmdem's coarse_grain_section (core/src/measure/fields.cpp) on a given grid."""
    mass = rad ** 3  # one density: the constant factor cancels in the means
    W = np.zeros((nz, nx))
    U = np.zeros((nz, nx, 3))
    V = np.zeros((nz, nx, 3))
    dy = pts[:, 1] - plane_y
    near = np.abs(dy) < w
    for q in np.nonzero(near)[0]:
        x = pts[q]
        i0 = max(0, int(np.ceil((x[0] - w - x0) / h)))
        i1 = min(nx - 1, int(np.floor((x[0] + w - x0) / h)))
        k0 = max(0, int(np.ceil((x[2] - w - z0) / h)))
        k1 = min(nz - 1, int(np.floor((x[2] + w - z0) / h)))
        if i1 < i0 or k1 < k0:
            continue
        gx = x0 + np.arange(i0, i1 + 1) * h - x[0]
        gz = z0 + np.arange(k0, k1 + 1) * h - x[2]
        r = np.sqrt(gx[None, :] ** 2 + dy[q] ** 2 + gz[:, None] ** 2)
        mw = np.where(r < w, mass[q] * (1 - r / w), 0.0)
        W[k0:k1 + 1, i0:i1 + 1] += mw
        U[k0:k1 + 1, i0:i1 + 1] += mw[..., None] * disp[q]
        V[k0:k1 + 1, i0:i1 + 1] += mw[..., None] * vel[q]
    filled = W > 0
    U[filled] /= W[filled][:, None]
    V[filled] /= W[filled][:, None]
    return W, U, V


def grid_for(pts, rad, axis_x, h):
    xlo, xhi = (pts[:, 0] - rad).min(), (pts[:, 0] + rad).max()
    zlo, zhi = min(0.0, (pts[:, 2] - rad).min()), max(0.0, (pts[:, 2] + rad).max())
    i_lo, i_hi = np.floor((xlo - axis_x) / h), np.ceil((xhi - axis_x) / h)
    k_lo, k_hi = np.floor(zlo / h), np.ceil(zhi / h)
    return axis_x + i_lo * h, k_lo * h, int(i_hi - i_lo + 1), int(k_hi - k_lo + 1)


def frames(run):
    """[(time, file)] of particles.pvd."""
    root = ET.parse(run / "particles.pvd").getroot()
    return [(float(d.get("timestep")), run / d.get("file")) for d in root.iter("DataSet")]


def strain_at(run):
    """A function time -> axial strain of the shear stage (interpolated in timeseries.csv)."""
    summary = json.loads((run / "summary.json").read_text()) if (run / "summary.json").exists() else {}
    stage = summary.get("specimen", {}).get("shear_stage", "shear")
    t, e = [], []
    for r in csv.DictReader(open(run / "timeseries.csv")):
        if r["stage"] == stage:
            t.append(float(r["time"]))
            e.append(float(r["axial_strain"]))
    if not t:
        raise SystemExit(f"{run}: no rows of stage '{stage}' in timeseries.csv")
    return lambda time: float(np.interp(time, t, e, left=np.nan)), t[0]


def check(run):
    worst = 0.0
    n = 0
    for vti in sorted((run / "vtk").glob("section_*.vti")):
        vtp = run / "vtk" / vti.name.replace("section_", "particles_").replace(".vti", ".vtp")
        if not vtp.exists():
            continue
        s, root = read_vtk_xml(vti)
        img = root.find("ImageData")
        x0, y0, z0 = map(float, img.get("Origin").split())
        h = float(img.get("Spacing").split()[0])
        e = list(map(int, img.get("WholeExtent").split()))
        nx, nz = e[1] - e[0] + 1, e[5] - e[4] + 1
        w = float(s["width"][0])
        p, _ = read_vtk_xml(vtp)
        W, U, V = coarse_grain(p["Points"], p["radius"], p["displacement"], p["velocity"], x0, z0, nx, nz, h, w, y0)
        d = 0.0
        for name, mine in (("displacement", U), ("velocity", V)):
            theirs = s[name].reshape(nz, nx, 3)
            scale = max(np.abs(theirs).max(), 1e-300)
            d = max(d, np.abs(mine - theirs).max() / scale)
        worst = max(worst, d)
        cnt = s["count"].reshape(nz, nx)
        if not np.array_equal(cnt > 0, W > 0):
            print(f"{vti.name}: filled samples differ ({int((cnt > 0).sum())} in frmdem, {int((W > 0).sum())} here)")
            return 1
        n += 1
        print(f"{vti.name}: {nx} x {nz} samples, {int((W > 0).sum())} filled, "
              f"largest relative difference {d:.2e}")
    if n == 0:
        print(f"{run}: no frame with both particles_N.vtp and section_N.vti")
        return 1
    print(f"checked {n} frames: largest relative difference {worst:.2e} (limit 1e-9)")
    return 0 if worst <= 1e-9 else 1


def plot(runs, labels, strains, out, spacing, width):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = []
    for run in runs:
        fr = frames(run)
        eps, t_shear = strain_at(run)
        fr = [(t, f) for t, f in fr if t >= t_shear]
        if not fr:
            raise SystemExit(f"{run}: no particle frame in the shear stage (vtk: true?)")
        first, _ = read_vtk_xml(fr[0][1])
        pts, rad = first["Points"], first["radius"]
        axis_x = 0.5 * (pts[:, 0].min() + pts[:, 0].max())
        plane_y = 0.5 * (pts[:, 1].min() + pts[:, 1].max())
        d = 2 * rad.mean()
        h = spacing or d
        w = width or 2 * d
        row = []
        for target in strains:
            t, f = min(fr, key=lambda tf: abs(eps(tf[0]) - target))
            a, _ = read_vtk_xml(f)
            x0, z0, nx, nz = grid_for(a["Points"], a["radius"], axis_x, h)
            W, U, V = coarse_grain(a["Points"], a["radius"], a["displacement"], a["velocity"], x0, z0, nx, nz,
                                   h, w, plane_y)
            row.append(dict(x0=x0, z0=z0, nx=nx, nz=nz, h=h, W=W, U=U, V=V, eps=eps(t), n=len(a["radius"])))
        panels.append(row)
    umax = max(np.linalg.norm(p["U"], axis=2).max() for row in panels for p in row) * 1e3
    fig, axes = plt.subplots(len(runs), len(strains), figsize=(2.6 * len(strains) + 1, 4.4 * len(runs)),
                             squeeze=False, constrained_layout=True)
    for r, row in enumerate(panels):
        for c, p in enumerate(row):
            ax = axes[r][c]
            x = (p["x0"] + np.arange(p["nx"]) * p["h"] - axis_x) * 1e3
            z = (p["z0"] + np.arange(p["nz"]) * p["h"]) * 1e3
            mag = np.linalg.norm(p["U"], axis=2) * 1e3
            mag = np.ma.masked_where(p["W"] <= 0, mag)
            im = ax.pcolormesh(x, z, mag, vmin=0, vmax=umax, cmap="jet", shading="nearest")
            vx, vz = p["V"][..., 0], p["V"][..., 2]
            sp = np.hypot(vx, vz)
            ref = np.percentile(sp[p["W"] > 0], 95) if (p["W"] > 0).any() else 1.0
            step = max(1, p["nx"] // 10)
            sl = (slice(None, None, step), slice(None, None, step))
            ax.quiver(x[::step], z[::step], (vx / ref)[sl], (vz / ref)[sl], color="k", scale=12, width=0.006)
            ax.set_aspect("equal")
            ax.set_title(f"{labels[r]}\naxial strain {100 * p['eps']:.1f} %", fontsize=9)
            if c == 0:
                ax.set_ylabel("z (mm)")
            ax.set_xlabel("x - axis (mm)")
    fig.colorbar(im, ax=axes, shrink=0.6, label="|displacement since the start of shear| (mm)")
    fig.savefig(out, dpi=80)
    print(f"wrote {out}: {len(runs)} runs x {len(strains)} strains, |u| up to {umax:.3g} mm")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="*", type=Path)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--strains", default="10,20,30", help="axial strains in percent, comma-separated")
    ap.add_argument("--labels", help="one label per run, comma-separated (default: folder names)")
    ap.add_argument("--spacing", type=float, default=0.0, help="sample spacing H in m (0: mean diameter)")
    ap.add_argument("--width", type=float, default=0.0, help="coarse-graining width W in m (0: twice H's default)")
    ap.add_argument("--check", type=Path, metavar="RUN")
    a = ap.parse_args()
    if a.check:
        sys.exit(check(a.check))
    if not a.runs or not a.out:
        ap.error("give run folders and --out, or --check RUN")
    labels = a.labels.split(",") if a.labels else [r.name for r in a.runs]
    if len(labels) != len(a.runs):
        ap.error("--labels needs one label per run")
    plot(a.runs, labels, [float(s) / 100 for s in a.strains.split(",")], a.out, a.spacing, a.width)


if __name__ == "__main__":
    main()
