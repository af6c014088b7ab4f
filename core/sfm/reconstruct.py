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

Frames: the world is view 0's model frame; ``R[v], t[v]`` map view v's model frame into
it (``X = R X_v + t``). When both cameras of the first pair are central the scale is
unknown: ``‖t_1‖ = 1`` and the BAs hold it (``scale_known`` False). The ray–point BA holds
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

from core.calib.pose import pose_from_rays
from core.errors import RaycalError
from core.jobs import Reporter
from core.models.base import CameraModel

from .bundle import BundleResult, ray_point_ba
from .errors import SfmError
from .motion import RelativeMotion, relative_motion
from .reprojection_ba import cluster_views, reprojection_ba
from .triangulate import triangulate

BA_MODES = ("ray-point", "reprojection", "both", "none")
MIN_MATCHES = 8             # rays of the first pair (the 8-point fallback's sample)
MIN_POSE_POINTS = 6         # triangulated points a further view must see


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
    bundles: name → :class:`BundleResult`; used (M,) bool: observations in the
    reconstruction; warnings: what else went wrong.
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
    used: np.ndarray
    bundles: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()

    @property
    def scale_known(self) -> bool:
        return bool(self.motion.scale_known)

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


def _first_pair(models, obs: _Obs, seed: int) -> tuple[RelativeMotion, np.ndarray]:
    """The relative motion of views 0 and 1 and the points it rejects (P,) bool."""
    ia, ib = _pair_rays(obs, 0, 1)
    if len(np.unique(obs.point[ia])) < MIN_MATCHES:
        raise SfmError(f"views 0 and 1 share {len(np.unique(obs.point[ia]))} matched points, "
                       f"at least {MIN_MATCHES} needed")
    central = tuple(models[v].kind == "central" for v in (0, 1))
    motion = relative_motion(obs.A[ia], obs.B[ia], obs.A[ib], obs.B[ib], central=central,
                             seed=seed)
    P = len(obs.ids)
    good = np.zeros(P, bool)
    good[obs.point[ia][motion.inliers]] = True
    shared = np.zeros(P, bool)
    shared[obs.point[ia]] = True
    return motion, shared & ~good


def _triangulate(obs: _Obs, R, t, use: np.ndarray, P: int):
    """World points (P, 3) (NaN where < 2 rays or ill-conditioned) from the used rows."""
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
    return np.where(tri.ok[:, None], tri.points, np.nan)


def _pose_view(model, obs: _Obs, v: int, X: np.ndarray):
    """Pose (R, t) of view v (view frame → world) from its rays of triangulated points."""
    rows = np.flatnonzero(obs.ok & (obs.view == v) & np.isfinite(X[obs.point]).all(1))
    if len(np.unique(obs.point[rows])) < MIN_POSE_POINTS:
        raise SfmError(f"view {v} sees {len(np.unique(obs.point[rows]))} triangulated points, "
                       f"at least {MIN_POSE_POINTS} needed")
    kind = "central" if model.kind == "central" else "noncentral"
    try:
        Ro, to = pose_from_rays(obs.A[rows], obs.B[rows], X[obs.point[rows]], kind, planar=False)
    except RaycalError as e:
        raise SfmError(f"view {v}: {e}") from None
    return Ro.T, -Ro.T @ to


def _linear(models, obs: _Obs, seed: int, rep: Reporter):
    """Linear start: poses (V, 3, 3), (V, 3), registered (V,), points (P, 3), motion, warnings."""
    V, P = len(models), len(obs.ids)
    motion, rejected = _first_pair(models, obs, seed)
    rep.step("relative motion")
    R, t = np.full((V, 3, 3), np.nan), np.full((V, 3), np.nan)
    R[0], t[0], R[1], t[1] = np.eye(3), np.zeros(3), motion.R, motion.t
    registered = np.zeros(V, bool)
    registered[:2] = True
    use = obs.ok & ~rejected[obs.point]
    X = _triangulate(obs, R, t, use & np.isin(obs.view, [0, 1]), P)
    warnings = []
    for v in range(2, V):
        try:
            R[v], t[v] = _pose_view(models[v], obs, v, X)
            registered[v] = True
        except SfmError as e:
            warnings.append(f"{e}: view {v} left out")
        rep.step(f"pose of view {v}")
    if V > 2:
        X = _triangulate(obs, R, t, use & registered[obs.view], P)
    rep.step("triangulation")
    return R, t, registered, X, motion, warnings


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
    R, t, registered, X, motion, warnings = _linear(models, obs, seed, rep)
    if (~obs.ok).any():
        warnings.insert(0, f"{int((~obs.ok).sum())} observations have no ray and are ignored")
    used = obs.ok & registered[obs.view] & np.isfinite(X[obs.point]).all(1)
    if np.isfinite(X).all(1).sum() < MIN_POSE_POINTS:
        raise SfmError("fewer than 6 points could be triangulated")
    bundles, Rf, tf, Xf = {}, R.copy(), t.copy(), X.copy()
    if n_ba:
        bundles, views, keep = _adjust(models, obs, R, t, X, used, ba, not motion.scale_known,
                                       loss, f_scale, cancel, rep)
        final = bundles["reprojection" if ba != "ray-point" else "ray-point"]
        Rf[views], tf[views], Xf[keep] = final.R, final.t, final.points
    n_obs = np.bincount(obs.point[used], minlength=len(obs.ids))
    return Reconstruction(Rf, tf, Xf, obs.ids, n_obs, registered, R, t, X, motion, used,
                          bundles, tuple(warnings))
