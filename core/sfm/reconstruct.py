"""The structure-from-motion pipeline for calibrated cameras of any kind (spec §7).

Matched observations (:class:`Tracks`) are turned into rays by each view's model; the
first two views give the relative motion (:func:`core.sfm.motion.relative_motion`, its
degeneracy check and fallbacks, RANSAC); their common points are triangulated; every
further view is posed from the rays of its already triangulated points (the linear pose
of a known object, refined on the ray–point cost) and all points are triangulated again
from every registered view (mid-point, then the optimal refinement); bundle adjustment
ends it:

* ``"ray-point"``: :func:`core.sfm.bundle.ray_point_ba`;
* ``"reprojection"``: :func:`core.sfm.reprojection_ba.reprojection_ba`, the rays of each
  camera (views sharing one model object share it) clustered into central clusters;
* ``"both"``: both from the same linear start, side by side (experiment E8); the
  reconstruction keeps the re-projection result, the ray–point one is in ``bundles``;
* ``"none"``: the linear reconstruction.

Two central cameras start from OpenCV's five-point solver (:mod:`.five_point`) where the
8-point motion fails or fits the matches worse (median angular residual): on a planar
scene the 8-point system is degenerate. Two views of a plane remain ambiguous (two
motions fit exactly); a third view resolves it. Other pairs whose linear motion fails or
has no consensus try the same solver on the central approximation, t with its scale.

Frames: the world is view 0's model frame; ``R[v], t[v]`` map view v's model frame into
it (``X = R X_v + t``). When both cameras of the first pair are central the scale is
unknown: ``‖t_1‖ = 1`` and the BAs hold it (``scale_known`` False) unless a further view
is non-central: its pose is then a similarity (pose and scale, refined on its rays) and
the world is rescaled to metric. The ray–point BA holds
``‖t_1‖`` at its linear value in every case: its cost is a sum of metric distances, which
falls with the square of the scene's scale, so where a rig observes the scale only
weakly (a stereo rig's point seen by one of its cameras) it shrinks the scene towards the
cameras (seen on E8's stereo + fisheye pair: ‖t_1‖ 12.7 → 0.11). The re-projection BA's
residuals are image offsets and refine the scale where the cameras observe it.

Synopsis::

    rec = reconstruct([cam_a, cam_b], Tracks(view, point, pixel), ba="both")
    rec.R, rec.t, rec.points, rec.point_ids      # (V, 3, 3), (V, 3), (P, 3), (P,)
    rec.bundles["ray-point"].history             # per-iteration cost
    json.dumps(rec.report())
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.optimize import least_squares

from core.geometry import rodrigues
from core.jobs import Reporter
from core.models.base import CameraModel

from .bundle import ray_point_ba
from .errors import SfmError
from .five_point import five_point_motion, five_point_with_scale
from .motion import RelativeMotion, angular_residuals, relative_motion
from .pose import pose_from_rays
from .reprojection_ba import cluster_views, reprojection_ba
from .triangulate import triangulate

BA_MODES = ("ray-point", "reprojection", "both", "none")
MIN_MATCHES = 8             # rays of the first pair (the 8-point fallback's sample)
MIN_POSE_POINTS = 6         # triangulated points a further view must see
OUTLIER_FACTOR = 10.0       # triangulated points off a ray by more × the median angle are dropped
PLANAR_POSE = 1e-3          # flatness below which a view is posed against the points' plane
PLANAR = 0.05               # flatness below which two central views of the points are ambiguous


@dataclass(frozen=True)
class Tracks:
    """Matched observations: view (M,) int, point (M,) int (any ids; one id is one scene
    point), pixel (M, 2) px in that view's image. A view may see a point more than once
    (the two images of a stereo rig)."""

    view: np.ndarray
    point: np.ndarray
    pixel: np.ndarray

    def __post_init__(self):
        try:
            view, point = np.asarray(self.view), np.asarray(self.point)
            pixel = np.asarray(self.pixel, float)
        except (TypeError, ValueError):
            raise SfmError("tracks: view, point and pixel must be numeric arrays") from None
        if view.ndim != 1 or point.shape != view.shape or pixel.shape != (len(view), 2):
            raise SfmError("tracks: view (M,), point (M,) and pixel (M, 2) must match in length")
        for name, a in (("view", view), ("point", point)):
            if len(a) and not np.issubdtype(a.dtype, np.integer):
                raise SfmError(f"tracks: {name} must hold integers")
        object.__setattr__(self, "view", view.astype(np.int64))
        object.__setattr__(self, "point", point.astype(np.int64))
        object.__setattr__(self, "pixel", pixel)


@dataclass(frozen=True)
class Reconstruction:
    """The outcome of :func:`reconstruct`.

    R (V, 3, 3), t (V, 3): view poses (view frame → world = view 0), NaN for views that
    could not be posed (registered False); points (P, 3) world, NaN where not triangulated;
    point_ids (P,): the tracks' ids; n_obs (P,): observations per point used; linear_R,
    linear_t, linear_points: the start before bundle adjustment; motion: the first
    pair's :class:`RelativeMotion` (nullity, method, warnings: the degeneracy report);
    scale_known: lengths are metric (a non-central camera observed them);
    bundles: name → :class:`BundleResult` (their points are those of ``adjusted`` (P,)
    bool, see :meth:`points_of`); used (M,) bool: observations in the reconstruction;
    warnings: what else went wrong.
    """

    R: np.ndarray
    t: np.ndarray
    points: np.ndarray
    point_ids: np.ndarray
    n_obs: np.ndarray
    registered: np.ndarray
    linear_R: np.ndarray
    linear_t: np.ndarray
    linear_points: np.ndarray
    motion: RelativeMotion
    scale_known: bool
    used: np.ndarray
    bundles: dict = field(default_factory=dict)
    adjusted: np.ndarray | None = None
    warnings: tuple[str, ...] = ()

    def points_of(self, name: str) -> np.ndarray:
        """(P, 3) points of one bundle adjustment (``"linear"`` for the start), NaN for
        points it did not adjust."""
        if name == "linear":
            return self.linear_points
        if name not in self.bundles:
            raise SfmError(f"no bundle adjustment {name!r}; ran: {', '.join(self.bundles)}")
        out = np.full_like(self.points, np.nan)
        out[self.adjusted] = self.bundles[name].points
        return out

    def report(self) -> dict:
        """JSON-safe summary: sizes, poses, the degeneracy report, BA histories."""
        ok = np.isfinite(self.points).all(1)
        return {
            "n_views": int(len(self.R)), "registered": self.registered.tolist(),
            "n_points": int(ok.sum()), "n_observations": int(self.used.sum()),
            "scale_known": self.scale_known,
            "motion": {"method": self.motion.method, "nullity": int(self.motion.nullity),
                       "inliers": int(np.sum(self.motion.inliers)),
                       "warnings": list(self.motion.warnings)},
            "poses": [{"R": R.tolist(), "t": t.tolist()} if np.isfinite(R).all() else None
                      for R, t in zip(self.R, self.t)],
            "bundles": {k: b.summary() for k, b in self.bundles.items()},
            "warnings": list(self.warnings),
        }


@dataclass
class _Obs:
    """Observations as rays: view, point (dense 0..P-1), A, B (M, 3) model frames, ok."""

    view: np.ndarray
    point: np.ndarray
    A: np.ndarray
    B: np.ndarray
    ok: np.ndarray
    ids: np.ndarray


def _rays(models: Sequence[CameraModel], tracks: Tracks) -> _Obs:
    if len(models) < 2:
        raise SfmError(f"reconstruction needs at least 2 views, got {len(models)}")
    for i, m in enumerate(models):
        if not isinstance(m, CameraModel):
            raise SfmError(f"view {i}: unknown camera model {type(m).__name__}")
    V, M = len(models), len(tracks.view)
    if M == 0 or tracks.view.min() < 0 or tracks.view.max() >= V:
        raise SfmError(f"tracks: no observations, or a view index outside 0..{V - 1}")
    A, B = np.full((M, 3), np.nan), np.full((M, 3), np.nan)
    for v in range(V):
        sel = tracks.view == v
        if sel.any():
            A[sel], B[sel] = models[v].unproject(tracks.pixel[sel])
    ok = np.isfinite(A).all(1) & np.isfinite(B).all(1)
    ids, point = np.unique(tracks.point, return_inverse=True)
    return _Obs(tracks.view, point, A, B, ok, ids)


def _pair_rays(obs: _Obs, a: int, b: int):
    """Every (ray in a, ray in b) pair of one point: (ia (K,), ib (K,)) observation rows."""
    ra = np.flatnonzero(obs.ok & (obs.view == a))
    rb = np.flatnonzero(obs.ok & (obs.view == b))
    pa, pb = obs.point[ra], obs.point[rb]
    order = np.argsort(pb, kind="stable")
    lo, hi = np.searchsorted(pb[order], pa, "left"), np.searchsorted(pb[order], pa, "right")
    n = hi - lo
    offset = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    return np.repeat(ra, n), rb[order[np.repeat(lo, n) + offset]]


def _flatness(X: np.ndarray) -> float:
    """RMS distance of the finite points X (P, 3) to their best plane / their RMS spread."""
    Y = X[np.isfinite(X).all(1)]
    sv = np.linalg.svd(Y - Y.mean(0), compute_uv=False)
    return float(sv[-1] / np.sqrt(np.sum(sv ** 2)))


def _median_residual(motion: RelativeMotion, rays) -> float:
    """Median angular ray–ray residual (rad) of a motion over the matched rays."""
    return float(np.median(angular_residuals(motion.R, motion.t, *rays)))


def _first_pair(models, obs: _Obs, seed: int) -> tuple[RelativeMotion, np.ndarray]:
    """The relative motion of views 0 and 1 and the points it rejects (P,) bool (none when
    fewer than MIN_MATCHES points are inliers: the BA then starts from every match). For
    two central cameras OpenCV's five-point motion replaces the 8-point one when that
    fails or has a larger median angular residual (a planar scene); for other pairs the
    five-point motion with t's scale does where the linear motion fails or has no
    consensus, if it fits better."""
    ia, ib = _pair_rays(obs, 0, 1)
    if len(np.unique(obs.point[ia])) < MIN_MATCHES:
        raise SfmError(f"views 0 and 1 share {len(np.unique(obs.point[ia]))} matched points, "
                       f"at least {MIN_MATCHES} needed")
    central = tuple(models[v].kind == "central" for v in (0, 1))
    rays = (obs.A[ia], obs.B[ia], obs.A[ib], obs.B[ib])
    alternative = five_point_motion if all(central) else five_point_with_scale
    try:
        motion = relative_motion(*rays, central=central, seed=seed)
    except SfmError as e:
        motion = alternative(*rays, seed=seed, warnings=(str(e),))
        if motion is None:
            raise
    if motion.method == "essential" or motion.inliers.sum() < MIN_MATCHES:
        alt = alternative(*rays, seed=seed, nullity=motion.nullity, warnings=motion.warnings)
        if alt is not None and _median_residual(alt, rays) < _median_residual(motion, rays):
            motion = alt
    P = len(obs.ids)
    good = np.zeros(P, bool)
    good[obs.point[ia][motion.inliers]] = True
    if good.sum() < MIN_MATCHES:                # no usable consensus: keep every match
        return motion, np.zeros(P, bool)
    shared = np.zeros(P, bool)
    shared[obs.point[ia]] = True
    return motion, shared & ~good


def _triangulate(obs: _Obs, R, t, use: np.ndarray, P: int):
    """World points (P, 3) from the used rows; NaN where < 2 rays, ill-conditioned, behind a
    ray or off a ray by more than OUTLIER_FACTOR × the median angle (distance / depth)."""
    rows = np.flatnonzero(use)
    v, p = obs.view[rows], obs.point[rows]
    order = np.lexsort((v, p))
    rows, p = rows[order], p[order]
    slot = np.arange(len(rows)) - np.searchsorted(p, p, "left")
    K = int(slot.max()) + 1 if len(rows) else 1
    O, D = np.full((P, K, 3), np.nan), np.full((P, K, 3), np.nan)
    Rv, tv = R[obs.view[rows]], t[obs.view[rows]]
    O[p, slot] = np.einsum("mij,mj->mi", Rv, obs.A[rows]) + tv
    D[p, slot] = np.einsum("mij,mj->mi", Rv, obs.B[rows])
    tri = triangulate(O, D)
    X = np.where(tri.ok[:, None], tri.points, np.nan)
    w = X[p] - O[p, slot]
    depth = np.einsum("mi,mi->m", w, D[p, slot])
    with np.errstate(invalid="ignore", divide="ignore"):
        angle = np.linalg.norm(w - depth[:, None] * D[p, slot], axis=1) / depth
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


def _pose_view(model, obs: _Obs, v: int, X: np.ndarray, scale_free: bool):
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
    planar = _flatness(Q) < PLANAR_POSE             # pose the plane's frame as a planar target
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


def _linear(models, obs: _Obs, seed: int, rep: Reporter):
    """Linear start: poses (V, 3, 3), (V, 3), registered (V,), points (P, 3), motion,
    scale_known, warnings."""
    V, P = len(models), len(obs.ids)
    motion, rejected = _first_pair(models, obs, seed)
    rep.step("relative motion")
    R, t = np.full((V, 3, 3), np.nan), np.full((V, 3), np.nan)
    R[0], t[0], R[1], t[1] = np.eye(3), np.zeros(3), motion.R, motion.t
    registered = np.zeros(V, bool)
    registered[:2] = True
    use = obs.ok & ~rejected[obs.point]
    X = _triangulate(obs, R, t, use & np.isin(obs.view, [0, 1]), P)
    warnings, scale_known = [], bool(motion.scale_known)
    for v in range(2, V):
        try:
            R[v], t[v], s = _pose_view(models[v], obs, v, X, not scale_known)
        except SfmError as e:
            warnings.append(f"{e}: view {v} left out")
        else:
            registered[v] = True
            if models[v].kind != "central" and not scale_known:
                X, t[:v], scale_known = s * X, s * t[:v], True
        rep.step(f"pose of view {v}")
    if V > 2:
        X = _triangulate(obs, R, t, use & registered[obs.view], P)
    rep.step("triangulation")
    return R, t, registered, X, motion, scale_known, warnings


def _adjust(models, obs, R, t, X, used, mode, scale_free, loss, f_scale, cancel, rep):
    """Bundle adjustments of ``mode`` from the linear start: name → BundleResult."""
    views = np.flatnonzero(np.isfinite(R).all((1, 2)))
    vmap = np.full(len(R), -1)
    vmap[views] = np.arange(len(views))
    keep = np.flatnonzero(np.isfinite(X).all(1))
    pmap = np.full(len(X), -1)
    pmap[keep] = np.arange(len(keep))
    rows = np.flatnonzero(used)
    v, p = vmap[obs.view[rows]], pmap[obs.point[rows]]
    args = (v, p, obs.A[rows], obs.B[rows], R[views], t[views], X[keep])
    opts = dict(loss=loss, f_scale=f_scale, cancel=cancel)
    out = {}
    if mode in ("ray-point", "both"):
        out["ray-point"] = ray_point_ba(*args, fix_scale=True, **opts)
        rep.step("ray-point bundle adjustment")
    if mode in ("reprojection", "both"):
        first = {id(models[u]): k for k, u in reversed(list(enumerate(views)))}
        groups = np.array([first[id(models[u])] for u in views])
        oc = cluster_views(v, obs.A[rows], obs.B[rows], groups)
        out["reprojection"] = reprojection_ba(*args, clusters=oc, fix_scale=scale_free, **opts)
        rep.step("re-projection bundle adjustment")
    return out, views, keep


def reconstruct(models: Sequence[CameraModel], tracks: Tracks, *, ba: str = "ray-point",
                loss: str = "linear", f_scale: float = 1.0, seed: int = 0, progress=None,
                cancel=None) -> Reconstruction:
    """Reconstruct the scene and the views' poses from matched observations (module
    docstring). models: one calibrated model per view (views may share one); tracks:
    the matches; ba: one of :data:`BA_MODES`; loss, f_scale: the BAs' robust loss and
    its scale; seed: RANSAC's. Raises SfmError on bad input or too few matches.
    """
    if ba not in BA_MODES:
        raise SfmError(f"unknown bundle adjustment {ba!r}; known: {', '.join(BA_MODES)}")
    if not isinstance(tracks, Tracks):
        raise SfmError("tracks must be a Tracks(view, point, pixel)")
    obs = _rays(models, tracks)
    n_ba = {"both": 2, "none": 0}.get(ba, 1)
    rep = Reporter(progress, cancel, total=2 + max(len(models) - 2, 0) + n_ba)
    rep.check()
    R, t, registered, X, motion, scale_known, warnings = _linear(models, obs, seed, rep)
    if (~obs.ok).any():
        warnings.insert(0, f"{int((~obs.ok).sum())} observations have no ray and are ignored")
    used = obs.ok & registered[obs.view] & np.isfinite(X[obs.point]).all(1)
    if np.isfinite(X).all(1).sum() < MIN_POSE_POINTS:
        raise SfmError("fewer than 6 points could be triangulated")
    bundles, Rf, tf, Xf, adjusted = {}, R.copy(), t.copy(), X.copy(), None
    if n_ba:
        bundles, views, keep = _adjust(models, obs, R, t, X, used, ba, not scale_known,
                                       loss, f_scale, cancel, rep)
        final = bundles["reprojection" if ba != "ray-point" else "ray-point"]
        Rf[views], tf[views], Xf[keep] = final.R, final.t, final.points
        adjusted = np.isin(np.arange(len(X)), keep)
    if registered.sum() == 2 and all(models[v].kind == "central" for v in (0, 1)) \
            and _flatness(Xf) < PLANAR:
        warnings.append("the points are nearly coplanar and seen by two central views: two "
                        "motions fit a plane exactly; add a view or off-plane points")
    n_obs = np.bincount(obs.point[used], minlength=len(obs.ids))
    return Reconstruction(Rf, tf, Xf, obs.ids, n_obs, registered, R, t, X, motion, scale_known,
                          used, bundles, adjusted, tuple(warnings))
