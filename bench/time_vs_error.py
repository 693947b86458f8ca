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
  triaxial  a small crushable triaxial test: examples/triaxial_quick_expansion.yaml
            cut to 400 grains (--grains), generated and consolidated once,
            then sheared to 30 % axial strain (--strain) at each setting:
            safety 0.05-0.5 at inertial number 1e-3, and I 1e-4 to 1e-2 at
            safety 0.2. Against the finest setting (safety 0.05, I 1e-4):
            RMS differences of the q/p and volumetric strain curves (over
            the reference's largest value), B_r, and the critical state
            (q/p and e over 29-30 %). A twin of the reference with a 2 %
            shorter step measures the spread that chaos alone gives: two DEM
            runs that differ by a hair part ways. About an hour on one core,
            most of it the reference and its twin (10.6 million steps each).

Usage: /usr/bin/python3 bench/time_vs_error.py [--parts impact,crush,triaxial]
           [--out DIR] [--frmdem build/bin/frmdem] [--grains 400] [--strain 0.30]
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
        if s["status"] in ("completed", "blowup"):
            return d, s
    path = os.path.join(out, name + ".yaml")
    with open(path, "w") as f:
        f.write(text)
    r = subprocess.run([frmdem, "run", path, "--out", d, "--threads", "1", "--quiet"],
                       capture_output=True, text=True)
    # Exit 3: the run stopped itself on a numerical blow-up (a result of the setting).
    if r.returncode not in (0, 3):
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


def triaxial_files(out, grains):
    """The quick expansion triaxial cut to `grains` grains (same grading, void
    ratio and aspect ratio): the preparation (generate, consolidate) as one run
    file, and a function giving the shear run file of a setting."""
    base = open(os.path.join(HERE, "examples", "triaxial_quick_expansion.yaml")).read()
    k = (grains / 1005.0) ** (1.0 / 3.0)  # length scale at the same void ratio
    radius, height = 7.0 * k, 28.0 * k  # mm
    base = base.replace("count: 1005", f"count: {grains}")
    base = base.replace("region: {shape: cylinder, radius: 7 mm, z_min: 0 mm, z_max: 28 mm}",
                        f"region: {{shape: cylinder, radius: {radius!r} mm, z_min: 0 mm, z_max: {height!r} mm}}")
    base = base.replace("point: [0, 0, 28 mm]", f"point: [0, 0, {height!r} mm]")
    base = base.replace("type: servo_cylinder, radius: 7 mm", f"type: servo_cylinder, radius: {radius!r} mm")
    head, protocol = base.split("\nprotocol:\n")
    head = f"# bench/time_vs_error.py: examples/triaxial_quick_expansion.yaml cut to {grains} grains\n" + \
        head[head.index("name: triaxial_quick_expansion"):]
    stages = ("\n" + protocol).split("\n  - name: ")
    consolidate = "  - name: " + stages[2] + "\n"
    shear = "  - name: " + stages[3].split("\n\noutput:")[0]
    tail = "\noutput:" + stages[3].split("\n\noutput:")[1]
    prepare = head.replace("name: triaxial_quick_expansion", "name: tve_prepare") + "\nprotocol:\n" + \
        "  - name: " + stages[1] + "\n" + consolidate + tail.replace("output:\n", "output:\n  vtk: false\n", 1)
    if "region: {shape: cylinder, radius: 7 mm" in prepare or "count: 1005" in prepare:
        sys.exit("examples/triaxial_quick_expansion.yaml changed: bench/time_vs_error.py must follow")

    def shear_file(name, packing, top_z, wall_radius, safety, inertial, strain):
        # The prepared packing between the walls where consolidation left them,
        # sheared at once. The packing file carries no tangential springs: every
        # setting starts from the same state without them. (A consolidation
        # here would not help: this small specimen's servos circle 100 kPa
        # +-3 % and never meet the settled test, so it runs to its 0.2 s limit.)
        text = head.replace("name: triaxial_quick_expansion", f"name: {name}")
        gen = text[text.index("particles:\n"):text.index("\nboundaries:")]
        text = text.replace(gen, f"particles: {{from: {packing}}}\n")
        text = text.replace(f"point: [0, 0, {height!r} mm]", f"point: [0, 0, {top_z!r}]")
        text = text.replace(f"type: servo_cylinder, radius: {radius!r} mm", f"type: servo_cylinder, radius: {wall_radius!r}")
        sh = shear.replace("inertial_number: 1e-3", f"inertial_number: {inertial}")
        sh = sh.replace("axial_strain: 30.2 %", f"axial_strain: {strain * 100!r} %")
        sh = sh.replace("stop: {time: 2 s,", "stop: {time: 20 s,")
        sh = sh.replace(", vtk_every: 10 ms", "")
        text += f"\ntime_step: {{safety: {safety}}}\n\nprotocol:\n" + sh + \
            "\n\noutput:\n  vtk: false\n  max_overlap: 0.8\n"
        return text
    return prepare, shear_file


def curve(ts, column, strains):
    """The shear stage's `column` against axial strain, linearly interpolated at `strains`."""
    rows_ = [r for r in ts if r["stage"] == "shear"]
    x = [float(r["axial_strain"]) for r in rows_]
    y = [float(r[column]) for r in rows_]
    out, j = [], 0
    for s in strains:
        while j + 2 < len(x) and x[j + 1] < s:
            j += 1
        w = (s - x[j]) / (x[j + 1] - x[j]) if x[j + 1] != x[j] else 0.0
        out.append(y[j] + w * (y[j + 1] - y[j]))
    return out


def triaxial(frmdem, out, grains, strain, settings, reference):
    prepare, shear_file = triaxial_files(out, grains)
    pd, ps = run(frmdem, out, "tve_prepare", prepare)
    packing = os.path.join(pd, "packing.csv")
    top_z = ps["boundaries"]["top"]["geometry"]["z"]
    wall_radius = ps["boundaries"]["wall"]["geometry"]["radius"]
    # Compared over the strain range where every run has rows: from 0.5 % (the
    # first rows measure the platen's start) to the end.
    strains = [0.005 + k * (strain - 0.006) / 200 for k in range(201)]

    def one(safety, inertial, tag=""):
        name = f"tve_triax_s{safety}_I{inertial}{tag}"
        d, summ = run(frmdem, out, name, shear_file(name, packing, top_z, wall_radius, safety, inertial, strain))
        if summ["status"] == "blowup":
            return {"summary": summ, "blowup": summ["message"]}
        ts = rows(os.path.join(d, "timeseries.csv"))
        sp = summ["specimen"]
        cs = sp.get("critical_state", {})
        sh = [s for s in summ["stages"] if s["name"] == "shear"][0]
        return {
            "summary": summ, "q_over_p": curve(ts, "q_over_p", strains),
            "eps_v": curve(ts, "volumetric_strain", strains),
            "br": summ["grading"]["relative_breakage"],
            "end_q_over_p": cs.get("q_over_p"), "end_e": cs.get("void_ratio"),
            "shear_steps": sh["steps"], "shear_wall": sh["wall_seconds"],
        }

    ref = one(*reference)
    # The same fine setting with the step 2 % shorter: DEM packings are chaotic,
    # so two runs differing by a hair part ways; an error of this size says
    # nothing about the setting.
    twin = one(reference[0] * 0.98, reference[1], "_twin")
    qp_scale = max(abs(v) for v in ref["q_over_p"])
    ev_scale = max(abs(v) for v in ref["eps_v"])
    results = []
    for (s, i), r in [((reference[0] * 0.98, reference[1]), twin)] + [((s, i), one(s, i)) for s, i in settings]:
        if "blowup" in r:
            results.append({"part": "triaxial", "setting": f"safety {s:g}, I {i:g}", "safety": s, "rate": f"I {i:g}",
                            "steps": r["summary"]["steps"], "wall_seconds": r["summary"]["wall_seconds"],
                            "dt": r["summary"]["dt"], "error": float("nan"), "stopped": r["blowup"]})
            continue
        res = {
            "part": "triaxial", "setting": f"safety {s:g}, I {i:g}" + (" (twin of the reference)" if r is twin else ""),
            "safety": s, "rate": f"I {i:g}", "steps": r["shear_steps"], "wall_seconds": r["shear_wall"],
            "dt": r["summary"]["dt"],
            "error_q_over_p": math.sqrt(sum((a - b) ** 2 for a, b in zip(r["q_over_p"], ref["q_over_p"])) / len(strains)) / qp_scale,
            "error_volumetric": math.sqrt(sum((a - b) ** 2 for a, b in zip(r["eps_v"], ref["eps_v"])) / len(strains)) / ev_scale,
            "error_br": r["br"] / ref["br"] - 1 if ref["br"] else float("nan"),
        }
        if r["end_q_over_p"] and ref["end_q_over_p"]:  # the critical state (mean over 29-30 %)
            res["error_cs_q_over_p"] = r["end_q_over_p"] / ref["end_q_over_p"] - 1
            res["error_cs_void_ratio"] = r["end_e"] / ref["end_e"] - 1
        res["error"] = max(abs(v) for k, v in res.items() if k.startswith("error_"))
        if r is twin:
            res["series"] = "spread"
        elif i == 1e-3:
            res["series"], res["label"] = "safety 0.05-0.5 at I = 1e-3", f"{s:g}"
            if s == 0.2:
                res["also"] = "I 1e-4 to 1e-2 at safety 0.2"  # the default is in both sweeps
        else:
            res["series"], res["label"] = "I 1e-4 to 1e-2 at safety 0.2", f"I {i:g}"
        results.append(res)
    refs = {"reference_steps": ref["shear_steps"], "reference_wall_s": ref["shear_wall"],
            "reference_B_r": ref["br"], "reference_end_q_over_p": ref["end_q_over_p"] or float("nan"),
            "reference_end_e": ref["end_e"] or float("nan")}
    return results, refs


def write(out, results, refs):
    keys = ["part", "setting", "safety", "rate", "steps", "dt", "wall_seconds", "error",
            "error_overlap", "error_duration", "error_energy", "error_force", "error_far_platen",
            "error_q_over_p", "error_volumetric", "error_br", "error_cs_q_over_p", "error_cs_void_ratio"]
    with open(os.path.join(out, "results.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in results:
            w.writerow(r)
    with open(os.path.join(out, "results.md"), "w") as f:
        f.write("references: " + ", ".join(f"{k} = {v:.6g}" for k, v in refs.items()) + "\n\n")
        f.write("| part | setting | steps | wall s | largest error | errors |\n|---|---|---|---|---|---|\n")
        for r in results:
            if "stopped" in r:
                f.write(f"| {r['part']} | {r['setting']} | {r['steps']} | {r['wall_seconds']:.3g} | stopped | "
                        f"numerical blow-up at step {r['steps']}: {r['stopped']} |\n")
                continue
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
            if "stopped" in r:  # blown up: drawn at the top of the axes, not joined
                ax.annotate(f"{r.get('label', r['safety'])}: blow-up", (r["steps"], 1), fontsize=7, color="red")
                ax.plot([r["steps"]], [1], "rx")
                continue
            if r.get("series") == "spread":
                ax.axhline(r["error"], color="grey", ls="--", lw=1, label="chaos spread: " + r["setting"])
                continue
            groups.setdefault(r.get("series", r["rate"]), []).append(r)
            if "also" in r:
                groups.setdefault(r["also"], []).append(dict(r, label=r["rate"]))
        for key, g in sorted(groups.items(), key=lambda kv: str(kv[0])):
            g.sort(key=lambda r: r["steps"])
            ax.loglog([r["steps"] for r in g], [max(r["error"], 1e-12) for r in g], "o-",
                      label=key if "series" in g[0] else
                      f"top platen {key} m/s" if key != "" else "safety 0.05-0.5")
            for r in g:
                ax.annotate(r.get("label", f"{r['safety']}"), (r["steps"], max(r["error"], 1e-12)), fontsize=7)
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
    ap.add_argument("--grains", type=int, default=400, help="triaxial: grains in the specimen")
    ap.add_argument("--strain", type=float, default=0.30, help="triaxial: axial strain at the end")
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
        elif part == "triaxial":
            settings = [(sf, 1e-3) for sf in (0.05, 0.1, 0.2, 0.3, 0.5)] + \
                [(0.2, i) for i in (1e-4, 3e-4, 3e-3, 1e-2)]
            r, ref = triaxial(frmdem, a.out, a.grains, a.strain, settings, (0.05, 1e-4))
        else:
            sys.exit(f"unknown part '{part}' (impact, crush, triaxial)")
        results += r
        refs.update(ref)
    write(a.out, results, refs)
    print(open(os.path.join(a.out, "results.md")).read())


if __name__ == "__main__":
    main()
