#!/usr/bin/python3
"""Figures of a campaign folder in the paper's style (Figs. 7-13).

Usage: tools/campaign_plots.py CAMPAIGN_DIR [--p-a PA] [--xi XI]

Reads CAMPAIGN_DIR/comparison/runs.csv (written by `frmdem campaign`) and
each completed run's folder under CAMPAIGN_DIR/runs/, and writes into
CAMPAIGN_DIR/comparison/:
  shear_<layout>.png   stress ratio and volumetric strain vs axial strain, a curve per pressure
  shear_<pressure>.png the same, a curve per layout
  gsd.png              final grading curves (percent passing by mass, log size), per pressure and layout
  breakage.png         B_r vs sigma_3 and volumetric strain at the end vs sigma_3, per layout
  csl.png              critical states in q-p, e-lg p and e-(p/p_a)^xi, with the fitted lines
Uses Debian's python3-matplotlib.
"""
import argparse
import csv
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read_runs(cdir):
    rows = list(csv.DictReader(open(cdir / "comparison" / "runs.csv")))
    return [r for r in rows if r["status"] == "completed"]


def shear_rows(run):
    summary = json.loads((run / "summary.json").read_text())
    stage = summary.get("specimen", {}).get("shear_stage")
    rows = [r for r in csv.DictReader(open(run / "timeseries.csv")) if r["stage"] == stage]
    return rows


def final_gsd(run):
    idx = run / "gsd" / "index.csv"
    if not idx.exists():
        return None
    last = list(csv.DictReader(open(idx)))[-1]
    sizes, passing = [], []
    for line in open(run / "gsd" / last["file"]):
        if line.startswith("#") or line.startswith("size"):
            continue
        s, p, _ = line.strip().split(",")
        sizes.append(1e3 * float(s))
        passing.append(float(p))
    return sizes, passing


def kpa(sigma):
    s = float(sigma)
    return f"{s / 1e6:g} MPa" if s >= 1e6 else f"{s / 1e3:g} kPa"


def shear_figure(path, curves, title):
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for label, rows in curves:
        ea = [100 * float(r["axial_strain"]) for r in rows]
        a1.plot(ea, [float(r["stress_ratio"]) for r in rows], lw=1, label=label)
        a2.plot(ea, [100 * float(r["volumetric_strain"]) for r in rows], lw=1, label=label)
    a1.set_ylabel("(σ1 − σ3)/σ3")
    a2.set_ylabel("volumetric strain (%) (compression +)")
    for a in (a1, a2):
        a.set_xlabel("axial strain (%)")
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("campaign_dir")
    ap.add_argument("--p-a", type=float, default=101325.0)
    ap.add_argument("--xi", type=float, default=0.7)
    a = ap.parse_args()
    cdir = Path(a.campaign_dir)
    out = cdir / "comparison"
    runs = read_runs(cdir)
    if not runs:
        raise SystemExit(f"{cdir}: no completed run in comparison/runs.csv")
    layouts = list(dict.fromkeys(r["layout"] for r in runs))
    pressures = sorted(set(float(r["sigma_3"]) for r in runs))
    data = {(r["layout"], float(r["sigma_3"])): r for r in runs}
    rows = {k: shear_rows(cdir / "runs" / v["label"]) for k, v in data.items()}
    written = []

    for lay in layouts:
        curves = [(kpa(p), rows[(lay, p)]) for p in pressures if (lay, p) in rows]
        f = out / f"shear_{lay}.png"
        shear_figure(f, curves, f"{lay}: drained triaxial shear")
        written.append(f)
    for p in pressures:
        curves = [(lay, rows[(lay, p)]) for lay in layouts if (lay, p) in rows]
        f = out / f"shear_{kpa(p).replace(' ', '')}.png"
        shear_figure(f, curves, f"σ3 = {kpa(p)}")
        written.append(f)

    # Final grading curves (Fig. 7).
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for (lay, p), r in sorted(data.items(), key=lambda kv: (kv[0][1], kv[0][0])):
        g = final_gsd(cdir / "runs" / r["label"])
        if g:
            ax.semilogx(g[0], g[1], lw=1, label=f"{lay}, {kpa(p)}")
    ax.axvline(0.074, color="k", lw=0.6, ls="--")
    ax.set_xlabel("particle size (mm)")
    ax.set_ylabel("percent passing by mass (%)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=6)
    fig.tight_layout()
    f = out / "gsd.png"
    fig.savefig(f, dpi=120)
    plt.close(fig)
    written.append(f)

    # B_r and final volumetric strain against sigma_3 (Figs. 8-9).
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for lay in layouts:
        ps = [p for p in pressures if (lay, p) in data]
        a1.plot([p / 1e3 for p in ps], [float(data[(lay, p)]["relative_breakage"]) for p in ps], "o-", label=lay)
        a2.plot([p / 1e3 for p in ps], [100 * float(data[(lay, p)]["volumetric_strain_end"]) for p in ps], "o-",
                label=lay)
    a1.set_ylabel("B_r (lost mass as fines)")
    a2.set_ylabel("volumetric strain at the end (%)")
    for x in (a1, a2):
        x.set_xlabel("σ3 (kPa)")
        x.grid(alpha=0.3)
        x.legend(fontsize=8)
    fig.tight_layout()
    f = out / "breakage.png"
    fig.savefig(f, dpi=120)
    plt.close(fig)
    written.append(f)

    # Critical-state lines (Figs. 12-13), fits as in comparison/csl.csv.
    fits = {r["layout"]: r for r in csv.DictReader(open(out / "csl.csv"))}
    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(14, 4))
    for k, lay in enumerate(layouts):
        ps = [p for p in pressures if (lay, p) in data and float(data[(lay, p)]["p_c"]) > 0]
        pc = [float(data[(lay, p)]["p_c"]) for p in ps]
        qc = [float(data[(lay, p)]["q_c"]) for p in ps]
        ec = [float(data[(lay, p)]["e_c"]) for p in ps]
        color = f"C{k}"
        a1.plot([x / 1e3 for x in pc], [y / 1e3 for y in qc], "o", color=color, label=lay)
        a2.semilogx([x / 1e3 for x in pc], ec, "o", color=color, label=lay)
        xs = [(x / a.p_a) ** a.xi for x in pc]
        a3.plot(xs, ec, "o", color=color, label=lay)
        fit = fits.get(lay, {})
        if fit.get("M"):
            m, eg, lam = float(fit["M"]), float(fit["e_gamma"]), float(fit["lambda_c"])
            top = max(pc) * 1.1
            a1.plot([0, top / 1e3], [0, m * top / 1e3], "-", color=color, lw=0.8,
                    label=f"M = {m:.3f} (R² {float(fit['r2_q']):.3f})")
            xt = [0, max(xs) * 1.1]
            a3.plot(xt, [eg - lam * x for x in xt], "-", color=color, lw=0.8,
                    label=f"λc = {lam:.4f} (R² {float(fit['r2_e']):.3f})")
    a1.set_xlabel("p (kPa)")
    a1.set_ylabel("q (kPa)")
    a2.set_xlabel("p (kPa)")
    a2.set_ylabel("e_c")
    a3.set_xlabel(f"(p / p_a)^{a.xi:g}")
    a3.set_ylabel("e_c")
    for x in (a1, a2, a3):
        x.grid(alpha=0.3, which="both")
        x.legend(fontsize=7)
    fig.tight_layout()
    f = out / "csl.png"
    fig.savefig(f, dpi=120)
    plt.close(fig)
    written.append(f)
    for f in written:
        print(f"wrote {f}")
    if any(math.isnan(float(r["relative_breakage"])) for r in runs):
        raise SystemExit("a run has no relative breakage")


if __name__ == "__main__":
    main()
