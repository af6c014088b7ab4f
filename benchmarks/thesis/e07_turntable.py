"""E7: turntable validation of the central and non-central calibrations of E6 (thesis
§7.5, Table 7.4): grid points posed with the frozen model must move on circles."""
from __future__ import annotations

import numpy as np

from core.calib.compare import pose_with_frozen_model
from core.sim import look_at, observe_dense, planar_grid, rotation_about

from .chain import ChainScene, chain_scenes
from .common import PITCH, SIGMA, Section, scene_size
from .e06_many_cameras import e6


def circle_fit_rms(P: np.ndarray) -> float:
    """RMS 3D distance of points P (N, 3) from their least-squares circle (plane fit, then
    algebraic circle fit in the plane, then distances to that circle)."""
    c = P.mean(axis=0)
    _, _, vt = np.linalg.svd(P - c)
    e1, e2, n = vt
    x, y = (P - c) @ e1, (P - c) @ e2
    A = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(A, x * x + y * y, rcond=None)
    cx, cy = sol[:2]
    r = np.sqrt(sol[2] + cx * cx + cy * cy)
    z = (P - c) @ n
    rad = np.hypot(x - cx, y - cy) - r
    return float(np.sqrt(np.mean(rad ** 2 + z ** 2)))


def turntable_centres(sc: ChainScene, n: int = 3, min_px: float = 120.0) -> np.ndarray:
    """(n, 2) pixels seen by the most grids, at least ``min_px`` apart (turntable centres)."""
    cnt = {}
    for iid in sc.ms.ids():
        for p in np.round(sc.ms[iid].pixels, 6):
            cnt[tuple(p)] = cnt.get(tuple(p), 0) + 1
    ranked = sorted(cnt, key=lambda p: -cnt[p])
    out = []
    for p in ranked:
        if all(np.hypot(p[0] - q[0], p[1] - q[1]) >= min_px for q in out):
            out.append(p)
        if len(out) == n:
            break
    return np.array(out)


def turntable(sc: ChainScene, cals: dict, n_pos: int, sigma: float, seed=0, n_tables=3):
    """Circle-fit RMS (% scene) of turntable trajectories posed with the C and NC models,
    pooled over ``n_tables`` turntables centred on well-covered directions."""
    cam = sc.cam
    _, pts = planar_grid(11, 11, PITCH)
    pts = pts - np.array([5.0, 5.0, 0.0])
    sq = {"C": [], "NC": []}
    posed_n = {"C": 0, "NC": 0}
    for c_px in turntable_centres(sc, n_tables):
        o, d = cam.unproject(c_px[None])
        o, d = o[0], d[0]
        centre = o + 11.0 * d
        R0 = look_at(centre, o)                     # its z (the grid normal) toward the camera
        axis = R0[:, 1]                             # the turntable axis: parallel to the grid
        pivot = centre - 2.0 * R0[:, 2]             # ... 2 units behind it
        Rs, ts = [], []
        for th in np.radians(np.linspace(-30.0, 30.0, n_pos)):
            Q = rotation_about(axis, th)
            Rs.append(Q @ R0)
            ts.append(Q @ (centre - pivot) + pivot)
        Rs, ts = np.array(Rs), np.array(ts)
        scene = scene_size(np.vstack([pts @ Rk.T + tk for Rk, tk in zip(Rs, ts)]))
        for kind in ("C", "NC"):
            cal = cals.get((sc.typ, kind))
            if cal is None:
                continue
            mdl = cal.model
            obs = observe_dense(cam, mdl.pixels, Rs, ts, noise=sigma, seed=seed,
                                extent=(-sc.half, -sc.half, sc.half, sc.half))
            traj = []
            for iid in obs.image_ids():
                im = obs.matches[iid]
                if len(im) < 12:
                    continue
                try:
                    R, t = pose_with_frozen_model(mdl, im.pixels, im.points)
                except ValueError:
                    continue
                traj.append(pts @ R.T + t)
            if len(traj) < 4:
                continue
            T = np.stack(traj, axis=1)                  # (points, positions, 3)
            sq[kind] += [(circle_fit_rms(T[i]) / scene * 100) ** 2 for i in range(len(T))]
            posed_n[kind] += len(traj)
    out = {k: float(np.sqrt(np.mean(v))) if v else float("nan") for k, v in sq.items()}
    out.update(C_n=posed_n["C"], NC_n=posed_n["NC"])
    return out


THESIS_E7 = [("Fisheye", "fisheye", 14, 0.64, 0.49), ("Spherical", "spherical", 19, 2.40, 1.60),
             ("Hyperbolic", "hyperbolic-offaxis", 12, 0.81, 1.17)]


def e7(quick=False, sigma=SIGMA, cache=None) -> Section:
    sec = Section("E7", "Turntable validation of central vs non-central (thesis §7.5, Table 7.4)",
                  "the C and NC calibrations of E6; 3 turntables (centred on the 3 best-covered "
                  "directions, ≥ 120 px apart), each a grid rotating ±30° about an axis "
                  "parallel to it, 2 units behind it, per-pixel matches at the "
                  f"calibrated pixels with σ = {sigma / PITCH:.1%} pitch, each position posed "
                  "with the frozen model (`pose_with_frozen_model`), a least-squares circle "
                  "fitted to each grid point's trajectory; RMS of the circle fits, % scene "
                  "(turntable grid points).")
    if cache is None or "cals" not in cache:
        cache = {"scenes": chain_scenes(quick, sigma)} if cache is None else cache
        e6(quick, sigma, cache)
    rows = []
    for name, typ, n, c_th, nc_th in THESIS_E7:
        sc = cache["scenes"][typ]
        r = turntable(sc, cache["cals"], n, sigma)
        rows.append([name, n, f"3 × {n} ({r['C_n']} / {r['NC_n']})", c_th, r["C"], nc_th,
                     r["NC"]])
        if typ == "fisheye" and "exact_fisheye" in cache:
            cz = turntable(sc, cache["exact_fisheye"], n, 0.0)
            sec.exact.append(("E7 fisheye, noise-free C model: circle-fit RMS (% scene)", cz["C"]))
    sec.tables.append(("", ["camera", "grids thesis", "grids ours (posed C / NC)",
                            "central thesis",
                            "central ours", "non-central thesis", "non-central ours"], rows))
    sec.notes.append("Thesis: NC better for fisheye and spherical, C better for the hyperbolic "
                     "camera (the text's remark is misplaced, docs/algorithms.md E7).")
    return sec
