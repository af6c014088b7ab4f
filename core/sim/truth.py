"""Ground truth for the linear-calibration tests and benchmarks: exact per-pixel matches.

Rays of a central, axial or non-central camera (camera frame, looking along +z)
are intersected with planar grids or cut at random depths (3D targets), so that
every pixel sees one known target point on every grid. Ground truth is returned
in the grid-0 frame (the model frame of the calibration).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from core.errors import RaycalError


@dataclass
class Truth:
    Q: np.ndarray          # (K, P, 3) target coordinates per grid and pixel
    R: np.ndarray          # (K, 3, 3) poses in the grid-0 frame
    t: np.ndarray          # (K, 3)
    o: np.ndarray          # (P, 3) ray origins in the grid-0 frame
    d: np.ndarray          # (P, 3) unit directions (camera → scene)
    center: np.ndarray | None = None
    axis_point: np.ndarray | None = None
    axis_dir: np.ndarray | None = None


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def directions(n, rng, half_fov_deg=50.0):
    """Unit directions in a cone about +z."""
    th = np.radians(half_fov_deg) * np.sqrt(rng.uniform(0, 1, n))
    ph = rng.uniform(0, 2 * np.pi, n)
    return np.column_stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])


def camera_rays(kind, n, rng, half_fov_deg=35.0):
    """(o (n,3), d (n,3), extra) of a camera of ``kind`` in its own frame.

    kinds: central, axial (points on a line), stereo (2 centres), rig (3 non-collinear
    centres), noncentral (generic lines), inplane-central etc.
    """
    d = directions(n, rng, half_fov_deg)
    extra = {}
    if kind == "central":
        o = np.zeros((n, 3))
        extra["center"] = np.zeros(3)
    elif kind == "axial":
        ax = _unit(np.array([1.0, 0.3, 0.2]))
        o = rng.uniform(-0.4, 0.4, n)[:, None] * ax
        extra["axis"] = (np.zeros(3), ax)
    elif kind == "stereo":
        c = np.array([[-0.3, 0, 0], [0.3, 0, 0]])
        o = c[rng.integers(0, 2, n)]
        extra["axis"] = (np.zeros(3), np.array([1.0, 0, 0]))
    elif kind == "rig":
        c = np.array([[-0.3, 0, 0], [0.3, 0, 0], [0.0, 0.35, 0.05]])
        o = c[rng.integers(0, 3, n)]
    elif kind == "noncentral":
        o = rng.uniform(-0.3, 0.3, (n, 3))
    else:
        raise RaycalError(f"unknown ray-truth camera kind {kind!r}")
    return o, d, extra


def grid_pose(rng, depth, tilt_deg=(10, 35)):
    """Pose of a grid facing the camera (its +z toward the camera) at ``depth``."""
    tilt = np.radians(rng.uniform(*tilt_deg))
    axd = rng.uniform(0, 2 * np.pi)
    axis = np.array([np.cos(axd), np.sin(axd), 0.0])
    R = (Rotation.from_rotvec(tilt * axis) * Rotation.from_euler("x", np.pi)
         * Rotation.from_euler("z", rng.uniform(0, 2 * np.pi))).as_matrix()
    t = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), depth])
    return R, t


def make_truth(kind="central", K=3, n=200, planar=True, seed=0, depths=None, poses=None,
               half_fov_deg=35.0):
    """Exact per-pixel matches of K grids (planar or 3D) seen by a camera of ``kind``."""
    rng = np.random.default_rng(seed)
    o, d, extra = camera_rays(kind, n, rng, half_fov_deg)
    depths = depths if depths is not None else [3.0 + 1.5 * k for k in range(K)]
    if poses is None:
        poses = [grid_pose(rng, depths[k]) for k in range(K)]
    Q = np.zeros((K, n, 3))
    for k, (R, t) in enumerate(poses):
        if planar:
            nrm = R[:, 2]
            lam = ((t - o) @ nrm) / (d @ nrm)
        else:
            lam = depths[k] + rng.uniform(-1.0, 1.0, n)
        X = o + lam[:, None] * d
        Q[k] = (X - t) @ R
    R0, t0 = poses[0]
    Rg = np.array([R0.T @ R for R, _ in poses])
    tg = np.array([R0.T @ (t - t0) for _, t in poses])
    og = (o - t0) @ R0
    dg = d @ R0
    tr = Truth(Q, Rg, tg, og, dg)
    if "center" in extra:
        tr.center = R0.T @ (extra["center"] - t0)
    if "axis" in extra:
        tr.axis_point = R0.T @ (extra["axis"][0] - t0)
        tr.axis_dir = R0.T @ extra["axis"][1]
    return tr


def ray_angle_deg(d_est, d_true):
    """Angles (deg) between estimated and true directions (sign-sensitive, exact near 0)."""
    a, b = _unit(d_est), _unit(d_true)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, -1)))


def line_distance(o_est, d_est, o_true):
    """Distance of the true origins from the estimated lines."""
    w = o_true - o_est
    return np.linalg.norm(w - np.sum(w * d_est, -1)[:, None] * d_est, axis=-1)


def pose_errors(R, t, R_true, t_true):
    """(max rotation error in rad, max relative translation error) over grids 1.."""
    rot = max(np.linalg.norm(Rotation.from_matrix(R[k] @ R_true[k].T).as_rotvec())
              for k in range(1, len(R)))
    tr = max(np.linalg.norm(t[k] - t_true[k]) / np.linalg.norm(t_true[k]) for k in range(1, len(R)))
    return rot, tr


def facing_poses(cam, K, rng, depths=(12.0, 17.0, 23.0, 29.0, 35.0), tilt_deg=(15.0, 35.0)):
    """K grid poses facing simulator camera ``cam`` along one viewing direction.

    Returns (R (K,3,3), t (K,3), camera_geometry dict); grid k's origin lies at
    depths[k] along the direction, its normal tilted by tilt_deg from the reverse ray.
    """
    from core.sim import camera_geometry

    w, h = cam.image_size
    u, v = np.meshgrid(np.linspace(10, w - 10, 24), np.linspace(10, h - 10, 24))
    o, d = cam.unproject(np.column_stack([u.ravel(), v.ravel()]))
    ok = np.isfinite(d).all(1)
    geo = camera_geometry(cam)
    ref = geo.get("center", geo.get("axis_point"))
    ref = np.nanmean(o, 0) if ref is None else np.asarray(ref, float)
    if len(getattr(cam, "centers", ())) > 1:                  # stereo, rig
        m = _unit(np.nanmean(d[ok], 0))
    else:       # a direction the camera surely sees, off the image centre (omni cameras)
        m = _unit(cam.unproject(np.array([[0.72 * w, 0.5 * h]]))[1][0])
    R, t = [], []
    for k in range(K):
        tilt = np.radians(rng.uniform(*tilt_deg))
        perp = _unit(np.cross(m, rng.normal(size=3)))
        n = -(Rotation.from_rotvec(tilt * perp).as_matrix() @ m)
        x = _unit(np.cross(rng.normal(size=3), n))
        R.append(np.column_stack([x, np.cross(n, x), n]))
        t.append(ref + depths[k] * m + rng.uniform(-1, 1, 3))
    return np.array(R), np.array(t), geo


def sim_dense(typ, K=3, seed=0, n_side=24, depths=(12.0, 17.0, 23.0, 29.0, 35.0),
              tilt_deg=(15.0, 35.0), half=12.0, noise=0.0):
    """Per-pixel matches of K overlapping planar grids seen by simulator camera ``typ``.

    The grids face the camera along its mean viewing direction at ``depths`` (target
    units), tilted by ``tilt_deg``, each a square of half-size ``half``. Returns a
    Truth in the grid-0 frame (o, d: the true rays of every pixel, NaN where none),
    the PixelTable of the observations and the camera.
    """
    from core.calib import build_pixel_table
    from core.sim import make_camera, observe_dense

    rng = np.random.default_rng(seed)
    cam = make_camera(typ, seed=seed)
    w, h = cam.image_size
    u, v = np.meshgrid(np.linspace(10, w - 10, n_side), np.linspace(10, h - 10, n_side))
    px = np.column_stack([u.ravel(), v.ravel()])
    R, t, geo = facing_poses(cam, K, rng, depths, tilt_deg)
    sc = observe_dense(cam, px, R, t, noise=noise, seed=seed, extent=(-half, -half, half, half))
    table = build_pixel_table([(i, sc.matches[i].pixels, sc.matches[i].points)
                               for i in sc.image_ids()], mode="exact")
    # true rays of the table's pixels, in the grid-0 frame
    ot, dt = cam.unproject(table.pixels)
    R0, t0 = R[0], t[0]
    tr = Truth(table.Q, np.array([R0.T @ Rk for Rk in R]),
               np.array([R0.T @ (tk - t0) for tk in t]), (ot - t0) @ R0, dt @ R0)
    if "center" in geo:
        tr.center = R0.T @ (np.asarray(geo["center"]) - t0)
    if "axis_point" in geo:
        tr.axis_point = R0.T @ (np.asarray(geo["axis_point"]) - t0)
        tr.axis_dir = R0.T @ np.asarray(geo["axis_dir"])
    return tr, table, cam, geo["kind"]


def sim_sparse(typ, K=3, seed=0, cols=14, rows=10, pitch=1.0, noise_px=0.0):
    """Chessboard-like corners of K overlapping planar grids seen by camera ``typ``.

    Returns (grids list of (image_id, pixels, points) for build_pixel_table, camera,
    R (K,3,3), t (K,3) true poses in the camera frame).
    """
    from core.sim import make_camera, observe_sparse, planar_grid

    rng = np.random.default_rng(seed)
    cam = make_camera(typ, seed=seed)
    ids, pts = planar_grid(cols, rows, pitch)
    pts = pts - np.array([pts[:, 0].mean(), pts[:, 1].mean(), 0.0])
    R, t, _ = facing_poses(cam, K, rng)
    sc = observe_sparse(cam, ids, pts, R, t, noise_px=noise_px, seed=seed)
    grids = [(i, sc.matches[i].pixels, sc.matches[i].points) for i in sc.image_ids()]
    return grids, cam, R, t


def true_plane_points(cam, pixels, R, t):
    """Target coordinates (P,3) where the rays of ``pixels`` meet the plane of pose (R, t)."""
    o, d = cam.unproject(pixels)
    n = R[:, 2]
    lam = ((t - o) @ n) / (d @ n)
    X = o + lam[:, None] * d
    q = (X - t) @ R
    q[:, 2] = 0.0
    return q
