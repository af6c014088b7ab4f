"""The linear start of the SfM pipeline (:func:`core.sfm.reconstruct.reconstruct`).

The observations become rays (each view's model); the first two views give candidate
motions — :func:`core.sfm.motion.relative_motion` (the generalised essential matrix, its
nullity check and fallbacks), and for two central cameras OpenCV's five-point solver and,
where the rays are those of a plane, the two motions its homography admits
(:mod:`.five_point`); for other pairs whose linear motion fails or has no consensus, the
five-point solver on the central approximation with t's scale. Their common points are
triangulated; every further view is posed from the rays of its triangulated points
(:func:`core.sfm.pose.pose_from_rays`; coplanar points as a planar target; a non-central
view fixes a scale-free world by a similarity) and all points are triangulated again
from every registered view. Triangulated points behind a ray or off a ray by more than
``OUTLIER_FACTOR`` × the median angle are dropped. With two views the candidate of the
smallest median angular residual is kept; with more, each candidate's start is built
and the one with most registered views, then the smallest median angle, is kept — two
views of a plane fit two motions exactly; a third view tells them apart.

Synopsis::

    obs = observation_rays(models, view, point, pixel)
    start = linear_start(models, obs, seed=0)
    start.R, start.t, start.points, start.motion, start.scale_known, start.warnings
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares

from core.geometry import rodrigues
from core.models.base import CameraModel

from .errors import SfmError
from .five_point import five_point_motion, five_point_with_scale, plane_motions
from .motion import RelativeMotion, angular_residuals, relative_motion
from .pose import pose_from_rays
from .triangulate import triangulate

MIN_MATCHES = 8             # rays of the first pair (the 8-point fallback's sample)
MIN_POSE_POINTS = 6         # triangulated points a further view must see
OUTLIER_FACTOR = 10.0       # triangulated points off a ray by more × the median angle are dropped
PLANAR_POSE = 1e-3          # flatness below which a view is posed against the points' plane
MAX_CANDIDATES = 4          # first-pair motions tried with three views or more


@dataclass
class Observations:
    """Observations as rays: view (M,), point (M,) dense 0..P-1, A, B (M, 3) the rays in
    their views' model frames, ok (M,) bool: the pixel has a ray; ids (P,) the point ids."""

    view: np.ndarray
    point: np.ndarray
    A: np.ndarray
    B: np.ndarray
    ok: np.ndarray
    ids: np.ndarray


def observation_rays(models: Sequence[CameraModel], view: np.ndarray, point: np.ndarray,
                     pixel: np.ndarray) -> Observations:
    """Rays of observations view (M,), point (M,), pixel (M, 2) of the views' models;
    SfmError for fewer than 2 views, an unknown model or a view index out of range."""
    if len(models) < 2:
        raise SfmError(f"reconstruction needs at least 2 views, got {len(models)}")
    for i, m in enumerate(models):
        if not isinstance(m, CameraModel):
            raise SfmError(f"view {i}: unknown camera model {type(m).__name__}")
    V, M = len(models), len(view)
    if M == 0 or view.min() < 0 or view.max() >= V:
        raise SfmError(f"tracks: no observations, or a view index outside 0..{V - 1}")
    A, B = np.full((M, 3), np.nan), np.full((M, 3), np.nan)
    for v in range(V):
        sel = view == v
        if sel.any():
            A[sel], B[sel] = models[v].unproject(pixel[sel])
    ok = np.isfinite(A).all(1) & np.isfinite(B).all(1)
    ids, dense = np.unique(point, return_inverse=True)
    return Observations(view, dense, A, B, ok, ids)


def observation_scales(models, obs: Observations, pixel: np.ndarray, rows: np.ndarray):
    """(len(rows),) px per radian (:func:`pixel_scale`) of the observations ``rows`` (with
    rays) of pixels (M, 2)."""
    k = np.ones(len(rows))
    for v in np.unique(obs.view[rows]):
        sel = obs.view[rows] == v
        k[sel] = pixel_scale(models[v], pixel[rows[sel]], obs.B[rows[sel]])
    return k


def pixel_scale(model: CameraModel, pixel: np.ndarray, B: np.ndarray) -> np.ndarray:
    """(N,) px per radian of the rays B (N, 3) of pixels (N, 2): the inverse of the median
    angle between a ray and those of its pixel shifted by 1 px to its 4 neighbours (the
    median: a shift across a rig's tile border or off the image does not count; the
    median of the other rays where none has a ray, 1 if none: the bundle adjustments'
    residuals are then ≈ px, the pixels' noise model)."""
    ang = []
    for du in ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)):
        _, B2 = model.unproject(pixel + du)
        ang.append(np.arccos(np.clip(np.sum(B * B2, axis=1), -1.0, 1.0)))
    ang = np.array(ang).reshape(4, -1)
    ang[~(ang > 0)] = np.nan
    with warnings.catch_warnings():            # all-NaN columns: handled below
        warnings.simplefilter("ignore", RuntimeWarning)
        k = 1.0 / np.nanmedian(ang, axis=0) if len(pixel) else np.zeros(0)
    good = np.isfinite(k)
    k[~good] = np.median(k[good]) if good.any() else 1.0
    return k


def pair_rays(obs: Observations, a: int, b: int):
    """Every (ray in a, ray in b) pair of one point: (ia (K,), ib (K,)) observation rows."""
    ra = np.flatnonzero(obs.ok & (obs.view == a))
    rb = np.flatnonzero(obs.ok & (obs.view == b))
    pa, pb = obs.point[ra], obs.point[rb]
    order = np.argsort(pb, kind="stable")
    lo, hi = np.searchsorted(pb[order], pa, "left"), np.searchsorted(pb[order], pa, "right")
    n = hi - lo
    offset = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    return np.repeat(ra, n), rb[order[np.repeat(lo, n) + offset]]


def flatness(X: np.ndarray) -> float:
    """RMS distance of the finite points X (P, 3) to their best plane / their RMS spread."""
    Y = X[np.isfinite(X).all(1)]
    sv = np.linalg.svd(Y - Y.mean(0), compute_uv=False)
    return float(sv[-1] / np.sqrt(np.sum(sv ** 2)))


def _median_residual(motion: RelativeMotion, rays) -> float:
    """Median angular ray–ray residual (rad) of a motion over the matched rays."""
    return float(np.median(angular_residuals(motion.R, motion.t, *rays)))


def ray_angles(O: np.ndarray, D: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(depth (K,), angle (K,)) of points X on rays (O, unit D) (K, 3): the depth along the
    ray and the distance from it over the depth (rad; NaN where X is NaN)."""
    w = X - O
    depth = np.einsum("mi,mi->m", w, D)
    with np.errstate(invalid="ignore", divide="ignore"):
        return depth, np.linalg.norm(w - depth[:, None] * D, axis=1) / depth


def world_rays(obs: Observations, R, t, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rays (O, D) (K, 3) of observation rows in the world frame."""
    Rv = R[obs.view[rows]]
    return (np.einsum("mij,mj->mi", Rv, obs.A[rows]) + t[obs.view[rows]],
            np.einsum("mij,mj->mi", Rv, obs.B[rows]))


def _triangulate(obs: Observations, R, t, use: np.ndarray, P: int):
    """World points (P, 3) from the used rows; NaN where < 2 rays, ill-conditioned, behind a
    ray or off a ray by more than OUTLIER_FACTOR × the median angle (distance / depth)."""
    rows = np.flatnonzero(use)
    v, p = obs.view[rows], obs.point[rows]
    order = np.lexsort((v, p))
    rows, p = rows[order], p[order]
    slot = np.arange(len(rows)) - np.searchsorted(p, p, "left")
    K = int(slot.max()) + 1 if len(rows) else 1
    O, D = np.full((P, K, 3), np.nan), np.full((P, K, 3), np.nan)
    O[p, slot], D[p, slot] = world_rays(obs, R, t, rows)
    tri = triangulate(O, D)
    X = np.where(tri.ok[:, None], tri.points, np.nan)
    depth, angle = ray_angles(O[p, slot], D[p, slot], X[p])
    seen = np.isfinite(angle)
    bound = max(OUTLIER_FACTOR * float(np.median(angle[seen])), 1e-9) if seen.any() else 0.0
    bad = np.unique(p[seen & ((depth <= 0) | (angle > bound))])
    X[bad] = np.nan
    return X


def _similarity(o, d, X, R, t):
    """(R, t, s) minimising Σ ‖(I − d dᵀ)(s R X + t − o)‖² from (R, t), s = 1: a non-central
    view's rays fix the scale of points X known up to scale."""
    def fun(x):
        Y = np.exp(x[6]) * (X @ (rodrigues(x[:3]) @ R).T) + t + x[3:6] - o
        return (Y - np.sum(Y * d, axis=1, keepdims=True) * d).ravel()
    sol = least_squares(fun, np.zeros(7), x_scale="jac")
    return rodrigues(sol.x[:3]) @ R, t + sol.x[3:6], float(np.exp(sol.x[6]))


def _pose_view(model, obs: Observations, v: int, X: np.ndarray, scale_free: bool):
    """Pose (R, t) of view v (view frame → world) from its rays of triangulated points, and
    the factor s (1, or where the world's scale is free and the view is non-central, the
    scale its rays give the world: X_metric = s X)."""
    rows = np.flatnonzero(obs.ok & (obs.view == v) & np.isfinite(X[obs.point]).all(1))
    if len(np.unique(obs.point[rows])) < MIN_POSE_POINTS:
        raise SfmError(f"view {v} sees {len(np.unique(obs.point[rows]))} triangulated points, "
                       f"at least {MIN_POSE_POINTS} needed")
    central = model.kind == "central"
    o, d, Q = obs.A[rows], obs.B[rows], X[obs.point[rows]]
    c = Q.mean(0)
    F = np.linalg.svd(Q - c)[2]                     # rows: the points' principal axes
    F[2] *= np.linalg.det(F)
    planar = flatness(Q) < PLANAR_POSE             # pose the plane's frame as a planar target
    Qp = (Q - c) @ F.T if planar else Q - c
    if planar:
        Qp[:, 2] = 0.0
    try:
        Ro, to = pose_from_rays(o, d, Qp, "central" if central or scale_free else "noncentral",
                                planar=planar)
    except SfmError as e:
        raise SfmError(f"view {v}: {e}") from None
    if planar:
        Ro = Ro @ F
    to = to - Ro @ c
    s = 1.0
    if scale_free and not central:
        Ro, to, s = _similarity(o, d, Q, Ro, to)
    return Ro.T, -Ro.T @ to, s




def motion_candidates(models, obs: Observations, seed: int):
    """Candidate motions of views 0 and 1, best (smallest median angular residual) first,
    and the rows (ia, ib) of their matched rays (module docstring)."""
    ia, ib = pair_rays(obs, 0, 1)
    if len(np.unique(obs.point[ia])) < MIN_MATCHES:
        raise SfmError(f"views 0 and 1 share {len(np.unique(obs.point[ia]))} matched points, "
                       f"at least {MIN_MATCHES} needed")
    central = tuple(models[v].kind == "central" for v in (0, 1))
    rays = (obs.A[ia], obs.B[ia], obs.A[ib], obs.B[ib])
    cands, error = [], None
    try:
        cands.append(relative_motion(*rays, central=central, seed=seed))
    except SfmError as e:
        error = e
    notes = cands[0].warnings if cands else (str(error),)
    null = cands[0].nullity if cands else -1
    if all(central):
        cands += [five_point_motion(*rays, seed=seed, nullity=null, warnings=notes)]
        cands += plane_motions(*rays, seed=seed, nullity=null, warnings=notes)
    elif not cands or cands[0].inliers.sum() < MIN_MATCHES:
        cands.append(five_point_with_scale(*rays, seed=seed, nullity=null, warnings=notes))
    cands = [m for m in cands if m is not None]
    if not cands:
        raise error
    cands.sort(key=lambda m: _median_residual(m, rays))
    return cands, ia


def _rejected(obs: Observations, ia: np.ndarray, motion: RelativeMotion) -> np.ndarray:
    """(P,) bool: points of the first pair that the motion takes as outliers (none when
    fewer than MIN_MATCHES points are inliers: the BA then starts from every match)."""
    P = len(obs.ids)
    good = np.zeros(P, bool)
    good[obs.point[ia][motion.inliers]] = True
    if good.sum() < MIN_MATCHES:
        return np.zeros(P, bool)
    shared = np.zeros(P, bool)
    shared[obs.point[ia]] = True
    return shared & ~good


@dataclass(frozen=True)
class LinearStart:
    """R (V, 3, 3), t (V, 3) view → world (NaN where not registered); registered (V,) bool;
    points (P, 3) world (NaN where not triangulated); motion: the first pair's; scale_known;
    use (M,) bool: the observations kept; warnings."""

    R: np.ndarray
    t: np.ndarray
    registered: np.ndarray
    points: np.ndarray
    motion: RelativeMotion
    scale_known: bool
    use: np.ndarray
    warnings: tuple[str, ...]

    def score(self, obs: Observations) -> tuple[int, float]:
        """(−registered views, median angle of the used rays to their points) (smaller is
        better)."""
        rows = np.flatnonzero(self.use & self.registered[obs.view]
                              & np.isfinite(self.points[obs.point]).all(1))
        if not len(rows):
            return (0, np.inf)
        angle = ray_angles(*world_rays(obs, self.R, self.t, rows), self.points[obs.point[rows]])[1]
        return (-int(self.registered.sum()), float(np.median(angle)))


def _start_from(models, obs: Observations, motion: RelativeMotion, ia) -> LinearStart:
    """The linear start from one first-pair motion (module docstring)."""
    V, P = len(models), len(obs.ids)
    R, t = np.full((V, 3, 3), np.nan), np.full((V, 3), np.nan)
    R[0], t[0], R[1], t[1] = np.eye(3), np.zeros(3), motion.R, motion.t
    registered = np.zeros(V, bool)
    registered[:2] = True
    use = obs.ok & ~_rejected(obs, ia, motion)[obs.point]
    X = _triangulate(obs, R, t, use & np.isin(obs.view, [0, 1]), P)
    warnings, scale_known = [], bool(motion.scale_known)
    for v in range(2, V):
        try:
            R[v], t[v], s = _pose_view(models[v], obs, v, X, not scale_known)
        except SfmError as e:
            warnings.append(f"{e}: view {v} left out")
            continue
        registered[v] = True
        if models[v].kind != "central" and not scale_known:
            X, t[:v], scale_known = s * X, s * t[:v], True
    if V > 2:
        X = _triangulate(obs, R, t, use & registered[obs.view], P)
    return LinearStart(R, t, registered, X, motion, scale_known, use, tuple(warnings))


def linear_start(models, obs: Observations, seed: int = 0) -> LinearStart:
    """The pipeline's start before bundle adjustment (module docstring)."""
    cands, ia = motion_candidates(models, obs, seed)
    if len(models) == 2:
        return _start_from(models, obs, cands[0], ia)
    starts = [_start_from(models, obs, m, ia) for m in cands[:MAX_CANDIDATES]]
    return min(starts, key=lambda s: s.score(obs))
