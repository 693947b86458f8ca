#!/usr/bin/python3
"""theta_0 of the max_contact_force criterion from an unbreakable run.

For each VTK frame of a run without breakage, the largest normal contact
force each grain has carried so far (Hertz, from the overlaps of touching
pairs; wall contacts and contact damping are not counted) is set against
its median Weibull strength F' = sigma_lim_0 (d/d_0)^(-3/m) (ln 2)^(1/m)
pi R^2 sin^2(theta_0) (Eqs. 4, 8). The theta_0 at which a fraction X of the
grains would have reached it is printed for each target X: the theta_0
that breaks X of the originals, to first order (breakage redistributes the
forces, and fragments add events of their own).

  /usr/bin/python3 tools/calibrate_theta0.py runs/paper_1MPa --targets 0.35 0.41

Material (G, nu) is read from the run's config.resolved.yaml.
"""
import argparse
import glob
import math
import os
import sys

import numpy as np
import yaml
from scipy.spatial import cKDTree
import vtk
from vtk.util.numpy_support import vtk_to_numpy


def load_frame(path):
    r = vtk.vtkXMLPolyDataReader()
    r.SetFileName(path)
    r.Update()
    out = r.GetOutput()
    x = vtk_to_numpy(out.GetPoints().GetData()).astype(float)
    rad = vtk_to_numpy(out.GetPointData().GetArray("radius")).astype(float)
    return x, rad


def largest_normal_force(x, rad, e_star):
    tree = cKDTree(x)
    pairs = tree.query_pairs(2 * rad.max(), output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    delta = rad[i] + rad[j] - np.linalg.norm(x[i] - x[j], axis=1)
    on = delta > 0
    i, j, delta = i[on], j[on], delta[on]
    r_star = rad[i] * rad[j] / (rad[i] + rad[j])
    f = 4.0 / 3.0 * e_star * np.sqrt(r_star) * delta ** 1.5
    fmax = np.zeros(len(rad))
    np.maximum.at(fmax, i, f)
    np.maximum.at(fmax, j, f)
    return fmax


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", help="run folder of an unbreakable run (vtk/particles_*.vtp, config.resolved.yaml)")
    ap.add_argument("--sigma-lim-0", type=float, default=500e6, help="Pa (Table 2: 500 MPa)")
    ap.add_argument("--weibull-modulus", type=float, default=10.0, help="m (Table 2: 10)")
    ap.add_argument("--d0", type=float, default=2e-3, help="characteristic diameter d_0, m")
    ap.add_argument("--targets", type=float, nargs="+", default=[0.035, 0.05, 0.1, 0.25, 0.35, 0.5],
                    help="fractions of the grains that reach their strength")
    ap.add_argument("--all-frames", action="store_true", help="print every frame, not only the last")
    a = ap.parse_args()

    cfg = yaml.safe_load(open(os.path.join(a.run, "config.resolved.yaml")))
    g = float(cfg["material"]["shear_modulus"])
    nu = float(cfg["material"]["poisson_ratio"])
    e_star = 2 * g * (1 + nu) / (2 * (1 - nu * nu))
    frames = sorted(glob.glob(os.path.join(a.run, "vtk", "particles_*.vtp")))
    if not frames:
        sys.exit(f"{a.run}: no vtk/particles_*.vtp frames")

    m = a.weibull_modulus
    print(f"# {a.run}: G = {g:.4g} Pa, nu = {nu}, sigma_lim_0 = {a.sigma_lim_0:.4g} Pa, m = {m}, d_0 = {a.d0} m")
    print("# frame, mean contact force (N), then theta_0 (deg) at which each target fraction reaches its strength")
    print("frame,mean_force," + ",".join(f"theta0_at_{t:g}" for t in a.targets))
    cum = None
    for k, path in enumerate(frames):
        x, rad = load_frame(path)
        f = largest_normal_force(x, rad, e_star)
        if cum is not None and len(cum) != len(f):
            sys.exit(f"{path}: the particle count changed; use a run without breakage")
        cum = f if cum is None else np.maximum(cum, f)
        d = 2 * rad
        strength = a.sigma_lim_0 * (d / a.d0) ** (-3.0 / m) * math.log(2) ** (1.0 / m)
        sin2 = np.minimum(cum / (strength * math.pi * rad ** 2), 1.0)
        theta = np.degrees(np.arcsin(np.sqrt(sin2)))
        # A fraction X reaches its strength at the (1 - X) quantile of theta.
        q = [np.quantile(theta, 1 - t) for t in a.targets]
        if a.all_frames or k == len(frames) - 1:
            print(f"{os.path.basename(path)},{f[f > 0].mean():.4g}," + ",".join(f"{v:.3f}" for v in q))


if __name__ == "__main__":
    main()
