"""E2: central calibration of a pinhole and a fisheye camera from 3 grids of different
sizes (thesis §5.4), with the straightness of perspective-synthesised segments."""
from __future__ import annotations

import numpy as np

from core.calib import central_planar
from core.models import GenericModel
from core.sim import look_at, make_camera

from .common import PITCH, SIGMA, Section, dense, lattice, linear_errors, poses_along


def synth_straightness(model, cam, rng, n_lines=12, n_pts=40):
    """RMS deviation from straightness (% of segment length) of 3D segments seen by the
    true camera and perspective-synthesised from ``model``'s ray directions (a virtual
    pinhole at the centre, camera frame)."""
    w, h = cam.image_size
    devs = []
    tries = 0
    while len(devs) < n_lines and tries < 50 * n_lines:
        tries += 1
        p = np.array([[rng.uniform(0.15, 0.85) * w, rng.uniform(0.15, 0.85) * h]])
        o, d = cam.unproject(p)
        if not np.isfinite(d).all():
            continue
        mid = o[0] + 10.0 * d[0]
        e = np.cross(d[0], rng.normal(size=3))
        e /= np.linalg.norm(e)
        X = mid + np.linspace(-2.5, 2.5, n_pts)[:, None] * e
        px = cam.project(X)
        ok = np.isfinite(px).all(axis=1)
        if ok.sum() < n_pts * 0.8:
            continue
        _, dm = model.unproject(px[ok])
        good = np.isfinite(dm).all(axis=1)
        if good.sum() < n_pts * 0.8:
            continue
        dm = dm[good]
        Rv = look_at(np.zeros(3), dm.mean(axis=0))
        loc = dm @ Rv
        if (loc[:, 2] <= 0.2).any():
            continue
        q = loc[:, :2] / loc[:, 2:3]
        c = q - q.mean(axis=0)
        vt = np.linalg.svd(c, full_matrices=False)[2]
        resid = c @ vt[1]
        length = np.ptp(c @ vt[0])
        devs.append(np.sqrt(np.mean(resid ** 2)) / length * 100)
    return float(np.sqrt(np.mean(np.square(devs)))) if devs else float("nan")


def e2_run(typ, quick, sigma, seed=0):
    opts = {"fov_deg": 180.0, "k1": 0.0} if typ == "fisheye" else {}
    cam = make_camera(typ, seed=seed, **opts)
    rng = np.random.default_rng(seed)
    w, h = cam.image_size
    m = cam.unproject(np.array([[0.5 * w, 0.5 * h]]))[1][0]
    base = 8.0
    R, t = poses_along(m, np.zeros(3), [base * f for f in (1, 2, 4)], (20.0, 50.0), rng, jitter=0.3)
    n = 24 if quick else 40
    px = lattice(cam.image_size, n, int(n * 0.75), margin=10)
    D = dense(cam, R, t, px, [base * f / 2 * 1.6 for f in (1, 2, 4)], noise=sigma, seed=seed)
    res = central_planar(list(D.table.Q))
    ps = D.table.common([0, 1, 2])
    rot, tr, ang, o, d = linear_errors(res, D, np.flatnonzero(D.table.seen.any(axis=0)), "central")
    cen = np.linalg.norm(res.center - D.centre_in_grid0(np.zeros(3))) / D.scene * 100
    s = res.singular_values / res.singular_values[0]
    has = np.isfinite(d).all(axis=1)
    # the calibrated model, expressed in the camera frame for the synthesis
    R0, t0 = D.R_cam[0], D.t_cam[0]
    oc, dc = o[has] @ R0.T + t0, d[has] @ R0.T
    cc = R0 @ res.center + t0
    model = GenericModel(pixels=D.table.pixels[has], origins=oc, directions=dc, kind="central",
                         image_size=tuple(cam.image_size), center=cc)
    ot, dt = cam.unproject(D.table.pixels[has])
    truth = GenericModel(pixels=D.table.pixels[has], origins=ot, directions=dt, kind="central",
                         image_size=tuple(cam.image_size), center=np.zeros(3))
    st = synth_straightness(model, cam, np.random.default_rng(seed + 1))
    st0 = synth_straightness(truth, cam, np.random.default_rng(seed + 1))
    return dict(rays=int(has.sum()), common=len(ps), ang=ang, cen=cen, rot=rot, tr=tr,
                gap=float(s[-1] / s[-2]), nullity=res.nullity, straight=st, straight0=st0)


def e2(quick=False, sigma=SIGMA) -> Section:
    sec = Section("E2", "Central calibration, pinhole and fisheye, 3 grids of different sizes "
                  "(thesis §5.4)",
                  "simulator `pinhole` (mild Brown distortion) and `fisheye` with fov 180°, "
                  "k1 = 0 (equidistant); 3 grids of sides 1×, 2×, 4× (12.8, 25.6, 51.2 units) "
                  "at "
                  "distances 1×, 2×, 4× (8, 16, 32 units), tilts 20–50°; per-pixel matches, "
                  f"σ = {sigma / PITCH:.1%} pitch; `central_planar` (algorithms.md §3.3) + "
                  "rays through the centre (§3.4). Straightness: 12 random 3D segments, "
                  "imaged by the true camera, perspective-synthesised through the calibrated "
                  "rays (interpolated between calibrated pixels).")
    rows, exact = [], []
    for typ in ("pinhole", "fisheye"):
        r = e2_run(typ, quick, sigma)
        z = e2_run(typ, quick, 0.0)
        rows.append([typ, "stable (singular-value analysis)", f"{r['nullity']} / {r['gap']:.1e}",
                     r["rays"], r["ang"], r["cen"], r["rot"], r["tr"], r["straight"],
                     r["straight0"]])
        exact += [(f"E2 {typ}: ray angle RMS (rad)", z["ang"]),
                  (f"E2 {typ}: centre error (% scene)", z["cen"]),
                  (f"E2 {typ}: max rotation error (rad)", z["rot"]),
                  (f"E2 {typ}: max translation error (% scene)", z["tr"])]
    sec.tables.append(("", ["camera", "thesis", "ours: nullity / s_min/s_next", "rays",
                            "ray angle RMS (rad)", "centre err (% scene)", "max rot. err (rad)",
                            "max t err (% scene)", "straightness (% length)",
                            "straightness, true rays (% length)"], rows))
    sec.exact += exact
    sec.notes += ["Thesis: qualitative (stable solutions; house right angle 89.5° by ray "
                  "intersection with E from 8 correspondences) — the reconstruction part is "
                  "SfM (E8) and is not run here.",
                  "The 'true rays' column is the synthesis with the exact rays at the same "
                  "calibrated pixels: the floor set by interpolating between calibrated pixels."]
    return sec
