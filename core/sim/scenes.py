"""Simulated scenes for the complete-calibration tests and benchmarks (chain, bundle
adjustment, outliers).

Grids face a simulator camera (core.sim.make_camera) from a window of its image, so
they overlap as the chaining needs. Dense ("per pixel") mode: for a fixed pixel set,
the target point each grid shows there; pixel noise of σ px per coordinate means the
point recorded for a pixel is the one the grid shows at that pixel displaced by
N(0, σ²) — the per-pixel analogue of a noisy detection, so the reprojection residual
of the true model is exactly that displacement. Outliers: the point recorded is the
one shown 5–50 px away, in a uniform direction.

Ground truth is returned in the camera (world) frame; :func:`to_model_frame` maps it
into a calibration's reference-grid frame.
"""
from __future__ import annotations

import numpy as np

from core.matches import ImageMatches, MatchSet
from core.sim import make_camera, observe_sparse, planar_grid, random_poses


def _rot(axis, ang):
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * K @ K


def facing_poses(cam, K, rng, extent, dist, window, tilt=(15.0, 45.0)):
    """K poses of a square grid (side ``extent``) centred on rays of random pixels of a
    centred window (fraction ``window`` of the image), at ``dist`` × extent along them,
    the printed side (+z) facing the camera, tilted by ``tilt`` degrees."""
    w, h = cam.image_size
    Rs, ts = [], []
    while len(Rs) < K:
        p = np.array([[w / 2 + rng.uniform(-1, 1) * window * w / 2,
                       h / 2 + rng.uniform(-1, 1) * window * h / 2]])
        o, d = cam.unproject(p)
        if not np.isfinite(d).all():
            continue
        o, d = o[0], d[0]
        c = o + rng.uniform(*dist) * extent * d
        perp = np.cross(d, rng.normal(size=3))
        perp /= np.linalg.norm(perp)
        n = _rot(perp, np.radians(rng.uniform(*tilt))) @ (-d)
        x = np.cross(rng.normal(size=3), n)
        x /= np.linalg.norm(x)
        Rs.append(np.column_stack([x, np.cross(n, x), n]))
        ts.append(c)
    return np.array(Rs), np.array(ts)


# per camera type: pixel step, distance range (× extent) and window that keep the
# grids large and overlapping in the image
DENSE_SETUP = {
    "pinhole": (20, (0.8, 1.6), 0.35), "stereo": (20, (0.8, 1.6), 0.35),
    "rig": (20, (0.8, 1.6), 0.35), "pushbroom": (20, (0.8, 1.6), 0.35),
    "fisheye": (6, (0.4, 0.8), 0.3), "parabolic": (6, (0.4, 0.8), 0.3),
    "hyperbolic": (6, (0.4, 0.8), 0.3), "spherical": (6, (0.4, 0.8), 0.3),
    # on-axis sphere (radius 1): grids 0.5–3 units from the mirror, where its axial nature
    # shows; at 4–8 the central model predicts it better (a slightly non-central camera,
    # docs/algorithms.md §5.6)
    "spherical-axial": (6, (0.05, 0.3), 0.3), "hyperbolic-offaxis": (6, (0.4, 0.8), 0.3),
}


def dense_scene(ctype, K=6, seed=0, noise_px=0.0, outliers=0.0, min_views=1, step=None,
                extent=10.0, size=(640, 480), camera_opts=None):
    """Per-pixel matches of K grids seen by simulator camera ``ctype`` (``camera_opts``:
    options of :func:`core.sim.make_camera`).

    Returns (MatchSet, truth dict with R, t (K,…) camera-frame poses, pixels (P,2), o, d
    (P,3) true rays, planted {image id: (N,) bool}, camera)."""
    cam = make_camera(ctype, image_size=size, seed=seed, **(camera_opts or {}))
    rng = np.random.default_rng(seed)
    st, dist, window = DENSE_SETUP[ctype]
    st = step or st
    R, t = facing_poses(cam, K, rng, extent, dist, window)
    w, h = size
    uu, vv = np.meshgrid(np.arange(st / 2, w, st), np.arange(st / 2, h, st))
    px = np.column_stack([uu.ravel(), vv.ravel()]).astype(float)
    o, d = cam.unproject(px)
    ok = np.isfinite(o).all(1) & np.isfinite(d).all(1)
    px, o, d = px[ok], o[ok], d[ok]

    def hit(k, oo, dd):
        n = R[k][:, 2]
        with np.errstate(all="ignore"):
            den = dd @ n
            lam = ((t[k] - oo) @ n) / den
            X = oo + lam[:, None] * dd
            q = (X - t[k]) @ R[k]
            inside = (lam > 0) & (den < 0) & (np.abs(q[:, 0]) <= extent / 2) \
                & (np.abs(q[:, 1]) <= extent / 2)
        q[:, 2] = 0.0
        q[~inside] = np.nan
        return q

    Q = np.stack([hit(k, o, d) for k in range(K)])            # (K, P, 3)
    views = np.isfinite(Q[..., 0]).sum(0)
    keep = views >= min_views
    px, o, d, Q = px[keep], o[keep], d[keep], Q[:, keep]
    ms = MatchSet(image_size=size)
    planted = {}
    rng_out = np.random.default_rng(seed + 1000)     # outliers apart: same noise with or without
    for k in range(K):
        m = np.isfinite(Q[k, :, 0])
        pk, qk = px[m], Q[k, m].copy()
        if noise_px > 0:
            o2, d2 = cam.unproject(pk + rng.normal(0, noise_px, pk.shape))
            qk = hit(k, o2, d2)
        pl = np.zeros(len(pk), bool)
        if outliers > 0:
            sel = np.flatnonzero(rng_out.random(len(pk)) < outliers)
            ang = rng_out.uniform(0, 2 * np.pi, len(sel))
            r = rng_out.uniform(5, 50, len(sel))
            o2, d2 = cam.unproject(pk[sel] + np.column_stack([np.cos(ang), np.sin(ang)]) * r[:, None])
            q2 = hit(k, o2, d2)
            good = np.isfinite(q2).all(1)
            qk[sel[good]] = q2[good]
            pl[sel[good]] = True
        fin = np.isfinite(qk).all(1)
        iid = f"g{k:02d}"
        ms.add_image(ImageMatches.new(iid, pk[fin], np.flatnonzero(m)[fin], qk[fin]))
        planted[iid] = pl[fin]
    return ms, {"R": R, "t": t, "pixels": px, "o": o, "d": d, "planted": planted, "camera": cam}


def random_board_scene(camera, n_grids, noise=0.0, seed=0, grid=(9, 6), pitch=0.1):
    """(MatchSet, R (K, 3, 3), t (K, 3)): the corners of a ``grid`` chessboard (``pitch``
    apart) at n_grids random poses fully in view of ``camera``, in-image corners only,
    σ = ``noise`` px."""
    ids, X = planar_grid(*grid, pitch)
    R, t = random_poses(camera, X, n_grids, seed=seed, min_visible=1.0)
    rng = np.random.default_rng(seed + 1000)
    ms = MatchSet(target="sim", image_size=camera.image_size)
    for k in range(n_grids):
        q = camera.project(X @ R[k].T + t[k])
        ok = np.isfinite(q).all(axis=1) & camera.in_image(q)
        q = q + noise * rng.standard_normal(q.shape)
        ms.add_image(ImageMatches.new(f"grid{k:02d}", q[ok], ids[ok], X[ok]))
    return ms, R, t


def sparse_scene(ctype, K=6, seed=0, noise_px=0.0, cols=12, rows=9, extent=10.0,
                 size=(640, 480)):
    """Chessboard corners (cols × rows, side ``extent``) of K grids facing ``ctype``."""
    cam = make_camera(ctype, image_size=size, seed=seed)
    rng = np.random.default_rng(seed)
    _, dist, window = DENSE_SETUP[ctype]
    R, t = facing_poses(cam, K, rng, extent, dist, window)
    ids, pts = planar_grid(cols, rows, extent / (cols - 1))
    pts = pts - np.array([pts[:, 0].mean(), pts[:, 1].mean(), 0.0])
    sc = observe_sparse(cam, ids, pts, R, t, noise_px=noise_px, seed=seed)
    ms = MatchSet(image_size=size)
    for iid in sc.image_ids():
        im = sc.matches[iid]
        if len(im):
            ms.add_image(ImageMatches.new(iid, im.pixels, im.point_ids, im.points))
    return ms, {"R": R, "t": t, "camera": cam, "ids": sc.image_ids()}


def angle_deg(a, b):
    """(N,) angle between unit vectors, degrees (atan2: accurate near 0)."""
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1),
                                 np.einsum("ij,ij->i", a, b)))


def to_model_frame(cal, ids, R, t):
    """True poses (K,3,3), (K,3) of the image ids ``ids`` mapped into the frame of the
    calibration's reference grid; returns (R0, t0, {id: (R, t)})."""
    ref = ids.index(cal.image_ids[0])
    R0, t0 = R[ref], t[ref]
    out = {iid: (R0.T @ R[j], R0.T @ (t[j] - t0)) for j, iid in enumerate(ids)}
    return R0, t0, out


def errors(cal, ms, truth, align=False):
    """Ray and pose errors of a generic calibration against the truth.

    align: measure ray angles after the rotation that best aligns the estimated ray
    directions with the true ones (the calibration's intrinsic accuracy, without the
    common-mode frame error inherited from the noisy reference grid).

    Returns dict: angle (P',) degrees per calibrated ray, line (P',) distance of the
    calibrated origin to the true ray (target units), rot (K,) max |ΔR| entry,
    trel (K-1,) relative translation error of the non-reference grids, pixels (P',2).
    """
    cam = truth["camera"]
    ids = ms.ids()
    R0, t0, poses = to_model_frame(cal, ids, truth["R"], truth["t"])
    m = cal.model
    o_true, d_true = cam.unproject(m.pixels)
    o_true, d_true = (o_true - t0) @ R0, d_true @ R0
    d_est = m.directions
    if align:              # remove the common rotation (the frame is only known up to it)
        U, _, Vt = np.linalg.svd(d_true.T @ d_est)
        Ra = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        d_est = d_est @ Ra.T
    ang = angle_deg(d_est, d_true)
    y = m.origins - o_true
    line = np.linalg.norm(y - np.einsum("ij,ij->i", y, d_true)[:, None] * d_true, axis=1)
    rot, trel = [], []
    for k, iid in enumerate(cal.image_ids):
        Rt, tt = poses[iid]
        rot.append(np.abs(cal.R[k] - Rt).max())
        if k:
            trel.append(np.linalg.norm(cal.t[k] - tt) / np.linalg.norm(tt))
    return {"angle": ang, "line": line, "rot": np.array(rot), "trel": np.array(trel),
            "pixels": m.pixels}
