"""E4: axial calibration of a stereo rig (thesis §6.6.2, Tables 6.5 and 6.6): the linear
axial solver, inside RANSAC and on all pixels, the rays before and after imposing the
axis, and the axial bundle adjustment against per-camera plane-based calibration."""
from __future__ import annotations

import warnings

import numpy as np

from core.calib import axial_planar
from core.calib.chain import calibrate_generic
from core.calib.degeneracy import DegenerateConfiguration
from core.calib.linear_base import pixel_residuals
from core.calib.ransac import ransac
from core.calib.rays import fit_axial, fit_central, fit_lines
from core.matches import ImageMatches, MatchSet
from core.sim import make_camera

from .baseline import rig_compare, rig_scene, tile_centres, zhang_per_tile
from .common import PITCH, SIGMA, Dense, Section, fmt, rot_angle


THESIS_E4 = [(1, 0.0438, 0.0342, 0.46, 0.75, 3.35), (2, 0.0603, 0.0491, 0.37, 0.61, 1.96)]


def axial_ransac(D: Dense, ps, threshold, seed=0):
    """The axial planar solver inside RANSAC over 12-pixel samples (thesis §6.6: 12 rays),
    scored by the per-pixel ray–point distance."""
    Qs = [D.table.Q[k][ps] for k in range(3)]

    def fit(idx):
        return axial_planar(*[Q[idx] for Q in Qs])

    def resid(res):
        return pixel_residuals("axial", Qs, res.R, res.t, axis=(res.axis_point, res.axis_dir))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        inl = ransac(len(ps), 12, fit, resid, threshold, seed=seed, max_iters=300)[1]
    return fit(np.flatnonzero(inl)), inl


def e4(quick=False, sigma=0.1 * SIGMA) -> Section:
    n_side = 30 if quick else 48
    sec = Section("E4", "Axial calibration of a stereo rig (thesis §6.6.2, Tables 6.5, 6.6)",
                  "simulator `stereo` (baseline 1, two tiles), 3 planar grids 24×24 units at "
                  f"5–10 units, per-pixel matches ({n_side}×{int(n_side * 0.75)} lattice), "
                  f"σ = {sigma / PITCH:.1%} pitch; `axial_planar` in RANSAC over 12-pixel "
                  "samples (LO; inlier bound 3 × the median residual of the all-pixel fit) "
                  "reported beside the all-pixel solution used for the tables; rays fitted "
                  "freely ('before the axis') and through the axis "
                  "('after'), axis points clustered into the two centres, then the axial bundle "
                  "adjustment (`calibrate_generic(…, \"axial\")`, reference grid 1); baseline: "
                  "per-camera plane-based calibration.")
    cam = make_camera("stereo", seed=0)
    out = {}
    for tag, s in (("noisy", sigma), ("exact", 0.0)):
        D = rig_scene(cam, 1, n_side, s, depths=(5.0, 7.0, 10.0))
        ps = D.table.common([0, 1, 2])
        # the linear axial solution on all common pixels (no outliers are planted) ...
        res = axial_planar(*D.table.Q[[0, 1, 2]][:, ps])
        r_all = pixel_residuals("axial", [D.table.Q[k][ps] for k in range(3)], res.R, res.t,
                                axis=(res.axis_point, res.axis_dir))
        # ... and inside RANSAC over 12-pixel samples (inlier bound: 3 × the median residual
        # of the all-pixel fit, as the 12-pixel fits amplify the noise far beyond σ)
        try:
            rres, inl = axial_ransac(D, ps, threshold=max(3 * float(np.median(r_all)), 1e-9))
            tile = cam.tile_of(D.table.pixels[ps])
            ransac = dict(inl=float(inl.mean()),
                          share=[float(inl[tile == j].mean()) for j in range(2)],
                          rot=max(rot_angle(rres.R[k], D.R[k]) for k in (1, 2)))
        except DegenerateConfiguration as e:
            ransac = dict(inl=float("nan"), share=[float("nan")] * 2, rot=float("nan"),
                          fail=str(e)[:80])
        psi = ps
        Qs = [D.table.Q[k][psi] for k in range(3)]
        # RMS over every point of the rays fitted freely / through the axis / the centres
        X = np.stack([Q @ res.R[k].T + res.t[k] for k, Q in enumerate(Qs)], axis=1)

        def rms_points(o, d):
            w_ = X - o[:, None, :]
            r = w_ - np.einsum("pki,pi->pk", w_, d)[..., None] * d[:, None, :]
            return float(np.sqrt(np.mean(np.sum(r ** 2, axis=-1))))

        o1, d1, _ = fit_lines(X, ref=np.full(3, np.nan))
        o2, d2, _ = fit_axial(X, res.axis_point, res.axis_dir)
        # cluster the rays' axis points into two centres (1D, by the largest gap)
        s_ax = (o2 - res.axis_point) @ res.axis_dir
        order = np.sort(s_ax)
        cut = order[int(np.argmax(np.diff(order)))] if len(order) > 1 else order[0]
        groups = (s_ax <= cut, s_ax > cut)
        cents = [res.axis_point + np.mean(s_ax[g]) * res.axis_dir for g in groups]
        o3, d3 = np.empty_like(o2), np.empty_like(d2)
        for g, c in zip(groups, cents):
            d3[g], _ = fit_central(X[g], c)
            o3[g] = c
        ms = MatchSet(image_size=tuple(cam.image_size))
        for k in range(3):
            m = D.table.seen[k]
            ms.add_image(ImageMatches.new(f"grid{k:02d}", D.table.pixels[m], np.flatnonzero(m),
                                          D.table.Q[k, m]))
        cal = calibrate_generic(ms, "axial", image_size=tuple(cam.image_size), reference="grid00",
                                pixel_mode="exact", robust=False)
        Rb = np.array([cal.pose(f"grid{k:02d}")[0] for k in range(3)])
        tb = np.array([cal.pose(f"grid{k:02d}")[1] for k in range(3)])
        mdl = cal.model
        cg = tile_centres(cam, mdl.pixels, mdl.origins, mdl.directions)
        zh = zhang_per_tile(cam, D.table, [0, 1, 2])
        rows = rig_compare(D.table, Rb, tb, cg, zh, D.scene)
        out[tag] = dict(n=len(psi), before=rms_points(o1, d1) / D.scene * 100,
                        after=rms_points(o2, d2) / D.scene * 100,
                        clustered=rms_points(o3, d3) / D.scene * 100,
                        ba=cal.ray_point_rms() / D.scene * 100, rows=rows,
                        rot_lin=max(rot_angle(res.R[k], D.R[k]) for k in (1, 2)),
                        rot_ba=max(rot_angle(Rb[k], D.R[k]) for k in (1, 2)),
                        ransac=ransac)
    r = out["noisy"]
    sec.tables.append(("Table 6.5 (ray–point RMS, % scene):",
                       ["images", "rays thesis", "rays ours", "points thesis", "points ours",
                        "before axis thesis", "before axis ours", "after axis thesis",
                        "after axis ours"],
                       [[3, 481, r["n"], "3×481", f"3×{r['n']}", 0.04, r["before"], 0.07,
                         r["after"]]]))
    rs = r["ransac"]
    sec.tables.append(("Further steps (ours): ray–point RMS, % scene, and pose errors:",
                       ["after axis", "rays through 2 clustered centres", "after axial BA",
                        "max rot. err linear (rad)", "max rot. err BA (rad)",
                        "RANSAC inlier fraction (cam 1 / cam 2)", "RANSAC max rot. err (rad)"],
                       [[r["after"], r["clustered"], r["ba"], r["rot_lin"], r["rot_ba"],
                         f"{fmt(rs['inl'])} ({fmt(rs['share'][0])} / {fmt(rs['share'][1])})",
                         rs["rot"]]]))
    tab = []
    for th, ours in zip(THESIS_E4, r["rows"]):
        tab.append([th[0]] + [v for pair in zip(th[1:], ours[1:]) for v in pair])
    hdr = ["camera"] + [f"{m} {w}" for m in ("R₂ (rad)", "R₃ (rad)", "t₂ (% scene)",
                                              "t₃ (% scene)", "centre (% scene)")
                        for w in ("thesis", "ours")]
    sec.tables.append(("Table 6.6 (axial generic after BA vs per-camera plane-based):", hdr, tab))
    z = out["exact"]
    sec.exact += [("E4 RMS before axis (% scene)", z["before"]),
                  ("E4 RMS after axis (% scene)", z["after"]),
                  ("E4 RMS after axial BA (% scene)", z["ba"]),
                  ("E4 max rotation error, linear (rad)", z["rot_lin"]),
                  ("E4 max rotation error, after BA (rad)", z["rot_ba"]),
                  ("E4 generic vs plane-based: largest Table 6.6 entry",
                   max(max(x[1:]) for x in z["rows"]))]
    sec.notes.append("As in the thesis the RMS rises once the axis is imposed (the free line "
                     "fit absorbs noise).")
    if not rs["inl"] >= 0.9:
        sec.notes.append("RANSAC over 12-pixel samples does not reach the all-pixel solution here: "
                         "the minimal fits of this nearly central rig amplify the noise, and the "
                         "consensus (LO, 3 rounds) stays at the fraction shown, spread evenly "
                         "over both cameras, with a worse pose; as no outliers are planted, the "
                         "tables use the all-pixel solution.")
    far = []
    for s in (SIGMA, 0.1 * SIGMA):
        D = rig_scene(cam, 1, n_side, s)                 # grids at 12–23 units
        ps = D.table.common([0, 1, 2])
        try:
            res = axial_planar(*D.table.Q[[0, 1, 2]][:, ps])
            far.append(f"σ = {s / PITCH:.1%}: max rotation error "
                       f"{max(rot_angle(res.R[k], D.R[k]) for k in (1, 2)):.2g} rad")
        except ValueError as e:
            far.append(f"σ = {s / PITCH:.1%}: refused ({str(e)[:60]})")
    sec.notes.append("Noise level: the linear axial solver is fragile on this nearly central rig "
                     "(baseline 1); with the grids at 12–23 units as in E1: " + "; ".join(far)
                     + ". Hence σ = 0.1 % pitch and grids at 5–10 units in this section.")
    return sec
