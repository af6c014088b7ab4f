"""Linear building blocks of generic calibration on the simulator: markdown tables of

1. the error that interpolating sparse features adds to per-pixel target points
   (docs/algorithms.md §6; plain 4-point homography vs. the quadratic-corrected local warp);
2. exact recovery of the linear solvers of each camera type's true kind from
   noise-free per-pixel matches (docs/algorithms.md §2–§4);
3. the nullities of the linear systems on each class of data (E11, docs/algorithms.md §5.7,
   §10.1).

Run: .venv/bin/python benchmarks/linear_calibration.py
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from core.calib import axial_planar, build_pixel_table, central_planar, fit_rays
from core.calib import noncentral_planar
from core.calib.degeneracy import NULLITY_TOL
from core.calib.nullity import spectrum
from core.sim.truth import (make_truth, pose_errors, ray_angle_deg, sim_dense, sim_sparse,
                            true_plane_points)

SEEDS = (0, 1, 2)


def interpolation_table():
    print("### Interpolation error (sparse 14×10 grids, 3 overlapping poses, seeds 0–2)\n")
    print("| camera | order | points | RMS (pitch) | p95 (pitch) | max (pitch) | pitch (px) "
          "| RMS (px equiv.) |")
    print("|---|---|---|---|---|---|---|---|")
    for typ in ("pinhole", "fisheye", "parabolic", "hyperbolic", "spherical", "stereo", "rig",
                "pushbroom"):
        for order in (1, 2):
            errs, pitch_px = [], []
            for seed in SEEDS:
                grids, cam, R, t = sim_sparse(typ, K=3, seed=seed)
                tab = build_pixel_table(grids, mode="interpolate", order=order)
                for k in range(3):
                    m = tab.interpolated[k]
                    q = true_plane_points(cam, tab.pixels[m], R[k], t[k])
                    errs.append(np.linalg.norm(tab.Q[k][m] - q, axis=1))
                    px = grids[k][1]
                    pitch_px.append(np.median(cKDTree(px).query(px, k=2)[0][:, 1]))
            e = np.concatenate(errs)
            pp = float(np.median(pitch_px))
            rms = float(np.sqrt(np.mean(e ** 2)))
            print(f"| {typ} | {order} | {len(e)} | {rms:.2e} | {np.percentile(e, 95):.2e} | "
                  f"{e.max():.2e} | {pp:.1f} | {rms * pp:.3f} |")
    print()


def exactness_table():
    print("### Exact recovery, noise-free per-pixel matches, 3 grids (seeds 0–2, worst case)\n")
    print("| camera | kind | solver | common pixels | rotation err (rad) | rel. translation err "
          "| ray angle err (°) |")
    print("|---|---|---|---|---|---|---|")
    for typ in ("pinhole", "fisheye", "parabolic", "hyperbolic", "spherical", "spherical-axial",
                "hyperbolic-offaxis", "stereo", "rig", "pushbroom"):
        worst, npx, solver, kind, fail = [0.0, 0.0, 0.0], [], "", "", ""
        for seed in SEEDS:
            tr, table, cam, kind = sim_dense(typ, K=3, seed=seed,
                                             n_side=40 if "spherical" in typ else 24)
            ps = table.common([0, 1, 2])
            npx.append(len(ps))
            try:
                if kind == "central":
                    solver, res = "central_planar", central_planar(list(table.Q))
                elif kind == "axial":
                    solver, res = "axial_planar", axial_planar(*table.Q[[0, 1, 2]][:, ps])
                else:
                    solver, res = "noncentral_planar", noncentral_planar(*table.Q[[0, 1, 2]][:, ps])
            except ValueError as e:
                fail = str(e)
                continue
            rot, trans = pose_errors(res.R, res.t, tr.R, tr.t)
            axis = None if res.axis_point is None else (res.axis_point, res.axis_dir)
            o, d, n = fit_rays(table, res.R, res.t, kind, center=res.center, axis=axis)
            ang = float(ray_angle_deg(d[ps], tr.d[ps]).max())
            worst = [max(worst[0], rot), max(worst[1], trans), max(worst[2], ang)]
        if fail:
            print(f"| {typ} | {kind} | {solver or kind + '_planar'} | {min(npx)}–{max(npx)} | "
                  f"refused: {fail} | | |")
        else:
            print(f"| {typ} | {kind} | {solver} | {min(npx)}–{max(npx)} | {worst[0]:.1e} | "
                  f"{worst[1]:.1e} | {worst[2]:.1e} |")
    print()


def nullity_table():
    print("### E11: nullities of the linear systems (noise-free, 250 pixels, our truth "
          "generator)\n")
    cams = ("central", "axial", "stereo", "rig", "noncentral")
    print("| system (columns) | data | " + " | ".join(cams) + " | reference |")
    print("|---|---|" + "---|" * len(cams) + "---|")
    rows = [("noncentral_planar", "joint T1,T2,T4 (23)", True, "§5.7: NC 1, A 3, C 8"),
            ("noncentral_planar_T1", "single T1 (14)", True, "§5.7: NC 1, A 2, C 5"),
            ("noncentral_3d_V", "NC-3D single V (30)", True, "A.1: C 21, A 18, NC 17"),
            ("noncentral_3d_V", "NC-3D single V (30)", False, "A.1: C-3D 19 (author: 5)"),
            ("noncentral_3d", "NC-3D joint V,W (53)", False, "—"),
            ("central_3d_V", "C-3D single V (12)", True, "A.1: C 7, NC 6 (author: A 6)"),
            ("central_3d_V", "C-3D single V (12)", False, "A.1: C-3D unique"),
            ("axial_planar_F", "axial 2-view F (9)", True, "unique for axial; NS for NC"),
            ("axial_3d_F", "axial 2-view F (16)", False, "unique for axial; NS for NC")]
    for system, label, planar, ref in rows:
        ng = 2 if system.startswith(("central_3d", "axial")) else 3
        vals = []
        for cam in cams:
            tr = make_truth(cam, K=3, n=250, planar=planar, seed=11)
            s = spectrum(system, list(tr.Q[:ng]))
            vals.append(str(int(np.sum(s <= NULLITY_TOL))))
        print(f"| {label} | {'planar' if planar else '3D'} | " + " | ".join(vals) + f" | {ref} |")
    print("\n(0 = no exact solution, \"NS\": the data do not fit the system's camera class.)\n")


if __name__ == "__main__":
    interpolation_table()
    exactness_table()
    nullity_table()
