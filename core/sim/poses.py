"""Random target poses that a simulated camera sees well, including degenerate motions.

    R, t = random_poses(camera, points, n=6, seed=0)                 # (6, 3, 3), (6, 3)
    R, t = random_poses(camera, points, 4, seed=1, mode="translation")

A pose maps target coordinates into the model frame: ``X = R @ X_target + t``.
A target is "seen" at a pose when at least ``min_visible`` of its points project
into the image; for a planar target (all Z = 0) a point only counts when the ray
reaches it from the printed side (+z of the target frame).

Placement: pick a camera ray (of a random pixel with a ray, so that omnidirectional
cameras get targets all around them, beside and behind for fields of view beyond
180°; among a few candidates the one farthest in the image from the targets placed
so far, for coverage), put the target centre at a distance drawn from ``distance``
(default 1 to 2.5 times the target's extent) along it, and tilt the target's normal
20–60° (``tilt_deg``) away from the ray, with a random rotation about the normal.

Modes (every pose of a degenerate mode derives from a first general pose R0, t0):

* ``general``: independent poses, as above;
* ``translation``: pure translation, ``R_k = R0``;
* ``rotation``: pure rotation about ``pivot`` (default: the camera centre, an axis
  point, or the point nearest to all rays): ``R_k = Q_k R0``, ``t_k - pivot = Q_k (t0 - pivot)``;
* ``coplanar``: every grid in the plane of the first (rotated and moved within it);
* ``parallel``: grids in distinct planes parallel to the first;
* ``inplane``: translation within the first grid's plane (``R_k = R0``, ``(t_k - t0) ⊥ n``).
"""
from __future__ import annotations

import math

import numpy as np

from core.errors import RaycalError
from core.geometry import rotation_about
from core.jobs import Reporter
from core.models.base import CameraModel, normalize
from core.models.generic import closest_point_to_rays

from .cameras import camera_geometry

MODES = ("general", "translation", "rotation", "coplanar", "parallel", "inplane")


class PoseError(RaycalError):
    """No pose satisfying the request was found (one-line reason)."""


def visible_mask(camera: CameraModel, points_world: np.ndarray, normal=None) -> np.ndarray:
    """(N,) bool: the point's image is in the image (any image, for multi-camera rigs)
    and, when ``normal`` (3,) is given, the ray reaches the point from the side the
    normal points to."""
    X = np.asarray(points_world, float)
    if hasattr(camera, "project_all"):
        allp = camera.project_all(X)                                      # (N, J, 2)
        N, J, _ = allp.shape
        px = allp.reshape(-1, 2)
        Xr = np.repeat(X, J, axis=0)
    else:
        px, Xr, N, J = camera.project(X), X, len(X), 1
    ok = camera.in_image(px)
    if normal is not None and ok.any():
        o, _ = camera.unproject(px[ok])
        ok[np.flatnonzero(ok)] = (o - Xr[ok]) @ np.asarray(normal, float) > 0
    return ok.reshape(N, J).any(axis=1)


def _ray_samples(camera: CameraModel, n: int = 48) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels (M, 2), origins, directions of camera rays on a grid over the image."""
    w, h = camera.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, n), np.linspace(0, h - 1, max(2, n * h // w)))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = camera.unproject(px)
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    if not ok.any():
        raise PoseError("the camera has no valid rays")
    return px[ok], o[ok], d[ok]


def _tilted_frame(rng, view_dir: np.ndarray, tilt_deg) -> np.ndarray:
    """Target rotation whose normal (3rd column) faces back along the view ray, tilted."""
    n0 = -normalize(view_dir)
    perp = normalize(np.cross(n0, rng.normal(size=3)))
    n = rotation_about(perp, math.radians(rng.uniform(*tilt_deg))) @ n0
    a = normalize(np.cross(n, rng.normal(size=3)))
    return np.column_stack([a, np.cross(n, a), n])


def default_pivot(camera: CameraModel) -> np.ndarray:
    """(3,) the camera centre, a point of its axis, or the point nearest to its rays."""
    g = camera_geometry(camera)
    if g["kind"] == "central":
        return g["center"]
    if g["kind"] == "axial":
        _, o, _ = _ray_samples(camera, 16)
        a, e = g["axis_point"], g["axis_dir"]
        return a + e * float(np.median((o - a) @ e))
    _, o, d = _ray_samples(camera, 16)
    c = closest_point_to_rays(o, d)
    return o.mean(axis=0) if c is None else c


def random_poses(camera: CameraModel, target_points: np.ndarray, n: int, seed=None,
                 mode: str = "general", min_visible: float = 0.6, tilt_deg=(20.0, 60.0),
                 distance=None, pivot=None, max_angle_deg: float = 30.0,
                 max_tries: int = 400, progress=None,
                 cancel=None) -> tuple[np.ndarray, np.ndarray]:
    """n target poses that ``camera`` sees (see the module docstring).

    target_points: (N, 3) target coordinates; n: number of poses; mode: one of
    :data:`MODES`; min_visible: least fraction of the points seen per pose;
    tilt_deg: range of the angle between the target normal and the viewing ray;
    distance: (min, max) distance of the target centre from the ray origin (target
    units; default 1–2.5 × the target extent); pivot: (3,) rotation centre for
    ``mode="rotation"``; max_angle_deg: largest rotation in that mode.
    Returns R (n, 3, 3), t (n, 3). Raises :class:`PoseError` when ``max_tries``
    attempts per pose find nothing. progress/cancel: see :mod:`core.jobs` (per pose).
    """
    if mode not in MODES:
        raise PoseError(f"unknown pose mode {mode!r}; known: {', '.join(MODES)}")
    if n < 1:
        raise PoseError(f"need at least one pose, got {n}")
    if not 0.0 < min_visible <= 1.0:
        raise PoseError(f"min_visible must be in (0, 1], got {min_visible}")
    draw = _PoseDraw(camera, np.asarray(target_points, float), np.random.default_rng(seed),
                     min_visible, tilt_deg, distance, max_tries)
    rep = Reporter(progress, cancel, total=n)
    rep.check()
    Rs, ts = [], []
    R0, t0 = draw.general()
    Rs.append(R0)
    ts.append(t0)
    rep.step("pose 0")
    piv = (default_pivot(camera) if pivot is None else np.asarray(pivot, float)) \
        if mode == "rotation" else None
    offsets: list[float] = []
    for k in range(1, n):
        R, t = draw.general() if mode == "general" else \
            _degenerate_pose(draw, mode, R0, t0, piv, max_angle_deg, offsets)
        Rs.append(R)
        ts.append(t)
        rep.step(f"pose {k}")
    return np.array(Rs), np.array(ts)


class _PoseDraw:
    """The random draw of poses of one target (points P (N, 3)) that a camera sees:
    viewing rays sampled over the image, spread apart (``used_px``)."""

    def __init__(self, camera, P, rng, min_visible, tilt_deg, distance, max_tries):
        self.camera, self.P, self.rng = camera, P, rng
        self.min_visible, self.tilt_deg, self.max_tries = min_visible, tilt_deg, max_tries
        self.centre = P.mean(axis=0)
        self.extent = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0)))
        self.dmin, self.dmax = ((1.0 * self.extent, 2.5 * self.extent) if distance is None
                                else map(float, distance))
        self.planar = bool(np.all(P[:, 2] == 0.0))
        self.check = P if len(P) <= 60 else P[np.linspace(0, len(P) - 1, 60).round().astype(int)]
        self.spx, self.so, self.sd = _ray_samples(camera)
        self.used_px: list[np.ndarray] = []

    def seen(self, R, t) -> bool:
        normal = R[:, 2] if self.planar else None
        if visible_mask(self.camera, self.check @ R.T + t, normal).mean() < self.min_visible:
            return False
        return visible_mask(self.camera, self.P @ R.T + t, normal).mean() >= self.min_visible

    def pick_ray(self, allowed=None):
        """(pixel, origin, direction) of a sampled ray (among ``allowed``), the farthest
        of 6 draws from the pixels used so far; None when none is allowed."""
        spx = self.spx
        cand = np.arange(len(spx)) if allowed is None else np.flatnonzero(allowed)
        if len(cand) == 0:
            return None
        idx = cand[self.rng.integers(len(cand), size=6)]
        if self.used_px:
            dist = np.min(np.linalg.norm(spx[idx][:, None] - np.array(self.used_px)[None],
                                         axis=2), axis=1)
            idx = idx[[int(np.argmax(dist))]]
        j = int(idx[0])
        return spx[j], self.so[j], self.sd[j]

    def general(self):
        """A tilted pose along a random viewing ray."""
        for _ in range(self.max_tries):
            px, o, d = self.pick_ray()
            R = _tilted_frame(self.rng, d, self.tilt_deg)
            t = o + self.rng.uniform(self.dmin, self.dmax) * d - R @ self.centre
            if self.seen(R, t):
                self.used_px.append(px)
                return R, t
        raise PoseError(f"no pose found where the camera sees {self.min_visible:.0%} of the target")


def _degenerate_pose(draw: _PoseDraw, mode, R0, t0, piv, max_angle_deg, offsets):
    """A pose related to the first one (R0, t0) as ``mode`` asks (module docstring);
    offsets: plane offsets of the parallel poses so far (appended to)."""
    rng, centre, extent, sd, so = draw.rng, draw.centre, draw.extent, draw.sd, draw.so
    n0 = R0[:, 2]
    off0 = float(n0 @ (R0 @ centre + t0))          # plane of the first grid: n0 · X = off0
    for _ in range(draw.max_tries):
        px = None
        if mode == "rotation":
            ang = math.radians(rng.uniform(min(5.0, max_angle_deg), max_angle_deg))
            Q = rotation_about(rng.normal(size=3), ang)
            R, t = Q @ R0, Q @ (t0 - piv) + piv
        elif mode == "translation":
            # rays reaching the printed side of a grid of orientation R0
            pick = draw.pick_ray(sd @ n0 < -0.1 if draw.planar else None)
            if pick is None:
                break
            px, o, d = pick
            R, t = R0, o + rng.uniform(draw.dmin, draw.dmax) * d - R0 @ centre
        else:  # a plane: the first one (coplanar, inplane) or a parallel one
            off = off0
            if mode == "parallel":
                off = off0 + rng.uniform(-0.5, 0.5) * extent
                if min(abs(off - x) for x in offsets + [off0]) < 0.05 * extent:
                    continue
            den = sd @ n0
            with np.errstate(divide="ignore", invalid="ignore"):
                lam = (off - so @ n0) / den
            # rays meeting the plane from its printed side, at a usable distance
            pick = draw.pick_ray((den < -0.1) & (lam >= 0.5 * draw.dmin) & (lam <= 1.5 * draw.dmax))
            if pick is None:
                continue
            px, o, d = pick
            lam_k = (off - o @ n0) / float(d @ n0)
            R = R0 if mode == "inplane" else \
                R0 @ rotation_about((0, 0, 1), rng.uniform(0, 2 * math.pi))
            t = o + lam_k * d - R @ centre
            t = t - (n0 @ (R @ centre + t) - off) * n0      # exactly in the plane
        if draw.seen(R, t):
            if mode == "parallel":
                offsets.append(float(n0 @ (R @ centre + t)))
            if px is not None:
                draw.used_px.append(px)
            return R, t
    raise PoseError(f"no {mode} pose found where the camera sees "
                    f"{draw.min_visible:.0%} of the target")
