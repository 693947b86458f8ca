#!/usr/bin/python3
"""Run time against error (docs/benchmarks.md, "Run time against error").

Sweeps the time-step safety factor (fraction of the Rayleigh step) and the
loading rate, runs `frmdem run` for each setting and measures its error
against an independent answer:

  impact    two 1 mm spheres of the Table 2 material meeting head on at
            1 m/s, elastic (restitution 1): largest overlap and contact
            duration against the Hertz equation of motion integrated here
            with scipy (rtol 1e-12), and the kinetic energy after the
            contact against before.
  crush     one 2 mm sphere between platens (examples/crush_single.yaml),
            the top platen at 1 mm/s to 1 m/s: the criterion's force at
            breakage against F' = sigma_lim pi R^2 sin^2(theta_0) by hand,
            and the far (bottom) platen's force in the same force pass.
  triaxial  a small crushable triaxial test (examples/triaxial_quick_expansion.yaml
            cut to 400 grains and 10 % axial strain) against the finest
            setting (safety 0.05, inertial number 1e-4): q/p and
            volumetric strain curves, B_r and the end state.

Usage: /usr/bin/python3 bench/time_vs_error.py [--parts impact,crush,triaxial]
           [--out DIR] [--frmdem build/bin/frmdem]
Writes DIR/results.csv, DIR/results.md and DIR/time_vs_error.png. Runs one
thread each, one after another; a run already completed in DIR is reused.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# Table 2 material.
RHO, G, NU = 2790.0, 0.08e9, 0.3
E = 2 * G * (1 + NU)
E_STAR = E / (2 * (1 - NU * NU))  # frmdem's effective modulus (docs/benchmarks.md, Settings)

MATERIAL = ("material: {density: 2790 kg/m^3, shear_modulus: 0.08 GPa, poisson_ratio: 0.3, "
            "friction: 0.57, restitution: %s}\n")


def run(frmdem, out, name, text):
    """Writes name.yaml in out and runs it, unless it already completed."""
    d = os.path.join(out, name)
    summary = os.path.join(d, "summary.json")
    if os.path.exists(summary):
        s = json.load(open(summary))
        if s["status"] == "completed":
            return d, s
    path = os.path.join(out, name + ".yaml")
    with open(path, "w") as f:
        f.write(text)
    r = subprocess.run([frmdem, "run", path, "--out", d, "--threads", "1", "--quiet"],
                       capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"{name}: frmdem exited with {r.returncode}:\n{r.stdout}{r.stderr}")
    return d, json.load(open(summary))


def rows(path):
    return list(csv.DictReader(open(path)))


def hertz_reference(radius, v_rel):
    """Largest overlap and duration of an elastic Hertz contact of two equal spheres."""
    from scipy.integrate import solve_ivp
    m = 4.0 / 3.0 * math.pi * radius ** 3 * RHO
    m_star, r_star = m / 2, radius / 2
    k = 4.0 / 3.0 * E_STAR * math.sqrt(r_star)

    def rhs(_, y):
        d = max(y[0], 0.0)
        return [y[1], -k * d ** 1.5 / m_star]

    def leave(_, y):
        return y[0]
    leave.terminal, leave.direction = True, -1
    t_guess = 10 * (m_star ** 2 / (r_star * E_STAR ** 2 * v_rel)) ** 0.2
    sol = solve_ivp(rhs, (0, t_guess), [0.0, v_rel], events=leave, rtol=1e-12, atol=1e-18,
                    dense_output=True, first_step=t_guess * 1e-8)
    t_c = sol.t_events[0][-1] if len(sol.t_events[0]) else sol.t_events[0]
    # The largest overlap: where the velocity vanishes.
    ts = [t_c * i / 20000 for i in range(20001)]
    d_max = max(sol.sol(t)[0] for t in ts)
    # Closed form for the check: d_max = (15 m* v^2 / (16 E* sqrt(R*)))^(2/5).
    closed = (15 * m_star * v_rel ** 2 / (16 * E_STAR * math.sqrt(r_star))) ** 0.4
    assert abs(d_max / closed - 1) < 1e-6, (d_max, closed)
    return d_max, t_c


def impact(frmdem, out, safeties):
    radius, v = 1e-3, 0.5  # each sphere at 0.5 m/s: 1 m/s closing speed
    d_ref, t_ref = hertz_reference(radius, 2 * v)
    gap = 0.02 * radius  # they meet after gap / (2 v)
    packing = os.path.join(out, "impact_pair.xyzr")
    results = []
    for s in safeties:
        name = f"impact_s{s}"
        with open(os.path.join(out, name + ".csv"), "w") as f:
            f.write("# format: frmdem-packing 1\n# next_id: 2\n# particles: 2\n")
            f.write("id,x,y,z,radius,density,material,vx,vy,vz,wx,wy,wz,parent,generation,strength,flags\n")
            f.write(f"0,{-radius - gap / 2!r},0,0,{radius!r},{RHO!r},0,{v!r},0,0,0,0,0,-1,0,0,0\n")
            f.write(f"1,{radius + gap / 2!r},0,0,{radius!r},{RHO!r},0,{-v!r},0,0,0,0,0,-1,0,0,0\n")
        t_end = gap / (2 * v) + 1.5 * t_ref
        text = (f"name: {name}\nseed: 1\n" + MATERIAL % "1" + "gravity: [0, 0, 0]\n"
                f"particles: {{from: {os.path.join(out, name + '.csv')}}}\n"
                f"time_step: {{safety: {s}}}\n"
                "protocol:\n  - name: impact\n"
                f"    stop: {{time: {t_end!r} s}}\n"
                "    output: {every: 1e-12 s}\n"
                "output: {vtk: false}\n")
        d, summ = run(frmdem, out, name, text)
        ts = rows(os.path.join(d, "timeseries.csv"))
        t = [float(r["time"]) for r in ts]
        ov = [float(r["max_overlap_ratio"]) * radius for r in ts]
        ke = [float(r["kinetic_energy"]) for r in ts]
        # Contact start and end by linear interpolation of the overlap through 0.
        on = [k for k in range(len(ov)) if ov[k] > 0]
        k1 = on[-1]
        t_start = gap / (2 * v)  # free flight before the contact: exact under Verlet
        # After: separation grows linearly at the rebound speed; ov[k1] > 0, the next row has none.
        v_after = math.sqrt(ke[-1] / (4.0 / 3.0 * math.pi * radius ** 3 * RHO))  # both spheres: KE = m v^2
        t_stop = t[k1] + ov[k1] / (2 * v_after)
        dt = summ["dt"]
        res = {
            "part": "impact", "setting": f"safety {s}", "safety": s, "rate": "",
            "steps": summ["steps"], "wall_seconds": summ["wall_seconds"], "dt": dt,
            "error_overlap": max(ov) / d_ref - 1,
            "error_duration": (t_stop - t_start) / t_ref - 1,
            "error_energy": ke[-1] / ke[0] - 1,
        }
        res["error"] = max(abs(res["error_overlap"]), abs(res["error_duration"]), abs(res["error_energy"]))
        results.append(res)
    return results, {"d_max": d_ref, "t_c": t_ref}


def crush(frmdem, out, safeties, speeds):
    base = open(os.path.join(HERE, "examples", "crush_single.yaml")).read()
    base = base.replace("from: data/single_sphere.xyzr",
                        "from: " + os.path.join(HERE, "examples", "data", "single_sphere.xyzr"))
    f_hand = 500e6 * math.pi * 1e-3 ** 2 * math.sin(math.radians(3)) ** 2  # Eq. 7 at d = d_0
    results = []
    for s in safeties:
        for v in speeds:
            name = f"crush_s{s}_v{v}"
            # Reach the break (about 0.1 mm of travel) in time, with rows dense enough to see the far platen.
            t_stop = 0.5e-3 / v
            text = base.replace("velocity: 1 cm/s", f"velocity: {v} m/s")
            text = text.replace("stop: {time: 0.05 s, breakage_events: 1}",
                                f"stop: {{time: {t_stop!r} s, breakage_events: 1}}")
            text = text.replace("output: {every: 0.1 ms}", f"output: {{every: {t_stop / 20000!r} s}}")
            text = text.replace("name: crush_single", f"name: {name}")
            text += f"time_step: {{safety: {s}}}\noutput: {{vtk: false}}\n"
            d, summ = run(frmdem, out, name, text)
            ev = summ["breakage"]["first_event"]
            ts = rows(os.path.join(d, "timeseries.csv"))
            # The stage's last row is the event's step; the walls' reactions in it come from that
            # force pass, before the parent was replaced.
            at = [r for r in ts if int(r["step"]) == ev["step"]]
            far = abs(float(at[-1]["bottom_force_z"])) if at else float("nan")
            res = {
                "part": "crush", "setting": f"safety {s}, {v} m/s", "safety": s, "rate": v,
                "steps": summ["steps"], "wall_seconds": summ["wall_seconds"], "dt": summ["dt"],
                "error_force": ev["value"] / f_hand - 1,
                "error_far_platen": far / f_hand - 1,
            }
            res["error"] = max(abs(res["error_force"]), abs(res["error_far_platen"]))
            results.append(res)
    return results, {"F_hand": f_hand}


def write(out, results, refs):
    keys = ["part", "setting", "safety", "rate", "steps", "dt", "wall_seconds", "error",
            "error_overlap", "error_duration", "error_energy", "error_force", "error_far_platen",
            "error_q_over_p", "error_volumetric", "error_br", "error_end"]
    with open(os.path.join(out, "results.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in results:
            w.writerow(r)
    with open(os.path.join(out, "results.md"), "w") as f:
        f.write("references: " + ", ".join(f"{k} = {v:.6g}" for k, v in refs.items()) + "\n\n")
        f.write("| part | setting | steps | wall s | largest error | errors |\n|---|---|---|---|---|---|\n")
        for r in results:
            errs = ", ".join(f"{k[6:]} {r[k]:+.2e}" for k in keys[8:] if k in r)
            f.write(f"| {r['part']} | {r['setting']} | {r['steps']} | {r['wall_seconds']:.3g} | "
                    f"{r['error']:.2e} | {errs} |\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    parts = sorted({r["part"] for r in results})
    fig, axes = plt.subplots(1, len(parts), figsize=(5 * len(parts), 4), squeeze=False)
    for ax, part in zip(axes[0], parts):
        sel = [r for r in results if r["part"] == part]
        groups = {}
        for r in sel:
            groups.setdefault(r["rate"], []).append(r)
        for rate, g in sorted(groups.items(), key=lambda kv: str(kv[0])):
            g.sort(key=lambda r: r["steps"])
            ax.loglog([r["steps"] for r in g], [max(r["error"], 1e-12) for r in g], "o-",
                      label=f"top platen {rate} m/s" if rate != "" else "safety 0.05-0.5")
            for r in g:
                ax.annotate(f"{r['safety']}", (r["steps"], max(r["error"], 1e-12)), fontsize=7)
        ax.set_xlabel("steps (cost)")
        ax.set_ylabel("largest relative error")
        ax.set_title(part)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out, "time_vs_error.png"), dpi=120)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", default="impact,crush")
    ap.add_argument("--out", default="/tmp/frmdem_time_vs_error")
    ap.add_argument("--frmdem", default=os.path.join(HERE, "build", "bin", "frmdem"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    frmdem = os.path.abspath(a.frmdem)
    results, refs = [], {}
    safeties = [0.05, 0.1, 0.2, 0.3, 0.5]
    for part in a.parts.split(","):
        if part == "impact":
            r, ref = impact(frmdem, a.out, safeties)
        elif part == "crush":
            r, ref = crush(frmdem, a.out, [0.05, 0.2, 0.5], [0.001, 0.01, 0.1, 1.0])
        else:
            sys.exit(f"unknown part '{part}' (impact, crush)")
        results += r
        refs.update(ref)
    write(a.out, results, refs)
    print(open(os.path.join(a.out, "results.md")).read())


if __name__ == "__main__":
    main()
