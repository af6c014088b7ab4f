"""E12: interpolation of sparse grid points and its effect on perspective synthesis
(thesis Fig. 4.4): straightness of a held-out grid's rows and columns."""
from __future__ import annotations

import numpy as np

from core.calib import build_pixel_table, central_planar, fit_rays
from core.calib.pixels import collinear_table
from core.models import GenericModel
from core.sim import look_at, make_camera, observe_sparse, planar_grid
from core.sim.truth import facing_poses

from .common import Section


def e12(quick=False, noise_px=0.1) -> Section:
    sec = Section("E12", "Interpolation of sparse grid points, effect on perspective synthesis "
                  "(thesis Fig. 4.4)",
                  "chessboard corners (14×10, pitch 1) of 3 grids seen by the simulator "
                  f"`pinhole` and `fisheye`, σ = {noise_px} px on the corners and noise-free; "
                  "per-pixel target points interpolated (`build_pixel_table(mode=\"interpolate\")`,"
                  " order 1: 4-point homography; order 2: with the quadratic correction), "
                  "`central_planar`, rays through the centre; a 4th grid not used in the "
                  "calibration is perspective-synthesised through the calibrated rays and the "
                  "straightness RMS of its rows and columns measured (% of line length).")
    rows = []
    for typ in ("pinhole", "fisheye"):
        cam = make_camera(typ, seed=2)
        rng = np.random.default_rng(2)
        ids, pts = planar_grid(14, 10, 1.0)
        pts = pts - np.array([6.5, 4.5, 0.0])
        R, t, _ = facing_poses(cam, 4, rng, depths=(9.0, 12.0, 15.0, 11.0))
        for sig in (0.0, noise_px):
            sc = observe_sparse(cam, ids, pts, R, t, noise_px=sig, seed=4)
            grids = [(i, sc.matches[i].pixels, sc.matches[i].points) for i in sc.image_ids()[:3]]
            held = sc.matches[sc.image_ids()[3]]
            vals = []
            # order 1, order 2, and order 2 collinearity-regularised (docs/algorithms.md §6:
            # 3 rounds of re-interpolation + recalibration)
            for order, rounds in ((1, 0), (2, 0), (2, 3)):
                tab = build_pixel_table(grids, mode="interpolate", order=order)
                try:
                    res = central_planar(list(tab.Q))
                    for _ in range(rounds):
                        tab = collinear_table(tab, grids, res.center, res.R, res.t)
                        res = central_planar(list(tab.Q))
                except ValueError as e:
                    vals.append(f"failed: {str(e)[:40]}")
                    continue
                o, d, _ = fit_rays(tab, res.R, res.t, "central", center=res.center)
                has = np.isfinite(d).all(axis=1)
                mdl = GenericModel(pixels=tab.pixels[has], origins=o[has], directions=d[has],
                                   kind="central", image_size=tuple(cam.image_size),
                                   center=res.center)
                vals.append(grid_line_straightness(mdl, held.pixels, held.point_ids, 14, 10))
            # the floor: the exact rays at the same calibrated pixels
            ot, dt = cam.unproject(tab.pixels[has])
            truth = GenericModel(pixels=tab.pixels[has], origins=ot, directions=dt, kind="central",
                                 image_size=tuple(cam.image_size), center=np.zeros(3))
            floor = grid_line_straightness(truth, held.pixels, held.point_ids, 14, 10)
            rows.append([typ, sig, "much straighter with collinearity", vals[0], vals[1],
                         vals[2], floor])
    sec.tables.append(("", ["camera", "σ (px)", "thesis", "ours: order 1 (homography)",
                            "ours: order 2 (quadratic)", "ours: with collinearity",
                            "floor: exact rays (% length)"], rows))
    sec.notes += ["'With collinearity': `core.calib.pixels.collinear_table` (docs/algorithms.md "
                  "§6, global "
                  "collinearity for central cameras): the interpolated points re-derived from "
                  "the centre and a direction field fitted over the features of all grids, "
                  "3 rounds with recalibration. The local (non-central) variant is not built.",
                  "Straightness is in % of the synthesised line's length; noise-free runs are not "
                  "exact here by construction (the interpolation error is what is measured)."]
    return sec


def grid_line_straightness(model, pixels, point_ids, cols, rows_) -> float:
    """RMS deviation (% of length) of the rows and columns of a held-out grid, synthesised
    as a perspective view through ``model``'s rays (virtual pinhole at the centre)."""
    d = model.unproject(pixels)[1]
    ok = np.isfinite(d).all(axis=1)
    if ok.sum() < 10:
        return float("nan")
    c = np.asarray(model.center, float)
    Rv = look_at(c, c + d[ok].mean(axis=0))
    loc = d @ Rv
    q = loc[:, :2] / loc[:, 2:3]
    r_id, c_id = point_ids // cols, point_ids % cols
    devs = []
    for lines, n_need in ((r_id, 5), (c_id, 4)):
        for v in np.unique(lines):
            m = ok & (lines == v)
            if m.sum() < n_need:
                continue
            p = q[m] - q[m].mean(axis=0)
            _, _, vt = np.linalg.svd(p, full_matrices=False)
            devs.append(np.sqrt(np.mean((p @ vt[1]) ** 2)) / np.ptp(p @ vt[0]) * 100)
    return float(np.sqrt(np.mean(np.square(devs)))) if devs else float("nan")
