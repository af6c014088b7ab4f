"""E3: axial calibration in simulation against the disparity from a truly axial camera
(thesis §6.6.1, Fig. 6.3d): a spherical mirror seen by two cameras, an off-axis hyperbolic
mirror, a tri-stereo rig with its third centre off the line."""
from __future__ import annotations

import numpy as np

from core.calib import axial_planar
from core.calib.degeneracy import DegenerateConfiguration
from core.sim import MultiPinholeCamera, make_camera
from core.sim.composite import SphereComposite

from .common import Section, angle_rad, dense, lattice, linear_errors, poses_along


def e3_camera(config: str, disparity: float):
    """The E3 camera of configuration a/b/c at a given disparity (target units)."""
    if config == "a":
        return SphereComposite(np.degrees(np.arcsin(min(disparity / 3.0, 1.0))))
    if config == "b":
        a, b = 5.0, 2.5
        c = np.hypot(a, b)
        # pinhole 5 units below the mirror tip on the axis, then moved across it
        return make_camera("hyperbolic-offaxis", a=a, b=b, rim=5.0,
                           offset=(disparity, 0.0, c + a - 5.0))
    f = 320 / 2 / np.tan(np.radians(30.0))
    centres = ((-40.0, 0.0, 0.0), (0.0, 0.0, 0.0), (40.0, disparity, 0.0))
    w = 640 // 3
    intr = tuple((f / 1.5, f / 1.5, (w - 1) / 2, 239.5) for _ in range(3))
    tiles = tuple((j * w, 0, w, 480) for j in range(3))
    rots = tuple(tuple(np.eye(3).ravel()) for _ in range(3))
    return MultiPinholeCamera(intr, centres, rots, tiles, (640, 480))


def e3_poses(config, cam, rng):
    if config == "c":
        return poses_along(np.array([0.0, 0.0, 1.0]), np.zeros(3), (300.0, 420.0, 560.0),
                           (15.0, 35.0), rng, jitter=20.0), 500.0
    px = lattice(cam.image_size, 24, 18)
    _, d = cam.unproject(px)
    m = np.nanmean(d, axis=0)
    return poses_along(m, np.zeros(3), (4.0, 6.0, 8.5), (15.0, 35.0), rng, jitter=0.3), 14.0


def e3(quick=False) -> Section:
    disp = {"a": (0.0, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2), "b": (0.0, 1e-4, 1e-3, 3e-3, 1e-2, 5e-2),
            "c": (0.0, 1e-3, 1e-2, 0.1, 0.5, 2.0)}
    if quick:
        disp = {k: v[:1] + v[2:5:2] for k, v in disp.items()}
    n_side = 30 if quick else 48
    sec = Section("E3", "Axial calibration in simulation vs disparity (thesis §6.6.1, Fig. 6.3d)",
                  "no noise; `axial_planar` (algorithms.md §4.4 with the completion) on 3 "
                  "per-pixel planar grids "
                  f"({n_side}×{int(n_side * 0.75)} lattice); mean angle between true and "
                  "reconstructed rays (rays forced to meet the recovered axis). (a) sphere r = 1, "
                  "perspective camera 3 units from its centre (left half) + orthographic camera "
                  "along the cap axis (right half), disparity = distance of the perspective centre "
                  "from the orthographic axis; (b) hyperbolic mirror, semi-axes a = 5, b = 2.5 "
                  "(axis lengths 10 and 5), pinhole 5 units from the tip, moved off the axis by "
                  "the disparity; (c) tri-stereo, centres 40 apart, 3rd centre moved off the line "
                  "by the disparity.")
    rows = []
    for config in ("a", "b", "c"):
        for dis in disp[config]:
            cam = e3_camera(config, dis)
            rng = np.random.default_rng(3)
            (R, t), half = e3_poses(config, cam, rng)
            px = lattice(cam.image_size, n_side, int(n_side * 0.75))
            D = dense(cam, R, t, px, half)
            ps = D.table.common([0, 1, 2])
            try:
                res = axial_planar(*D.table.Q[[0, 1, 2]][:, ps])
                d = linear_errors(res, D, ps, "axial")[4]
                a = angle_rad(d[ps], D.d[ps])
                mean = float(np.nanmean(a))
                note = "; ".join(w for w in res.warnings if "fit" in w)[:80]
            except (DegenerateConfiguration, ValueError) as e:
                mean, note = float("nan"), f"refused: {str(e)[:80]}"
            rows.append([config, dis, len(ps),
                         "0" if dis == 0 else "> 0, grows with disparity", mean, note])
            if dis == 0:
                sec.exact.append((f"E3 ({config}) disparity 0: mean ray angle error (rad)", mean))
    sec.tables.append(("", ["config", "disparity (units)", "common pixels", "thesis (rad)",
                            "ours: mean ray angle error (rad)", "library note"], rows))
    sec.notes.append("Thesis curves are not tabulated: only 'exactly 0 at disparity 0, growing "
                     "with it' can be compared.")
    return sec
