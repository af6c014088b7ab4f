"""The structure-from-motion pipeline for calibrated cameras of any kind (spec §7).

Matched observations (:class:`Tracks`) are turned into rays by each view's model and
the linear start is built (:mod:`.start`: the first pair's motion — the generalised
essential matrix with its degeneracy check and fallbacks, OpenCV's five-point solver and
a plane's two motions for central pairs — further views posed from the rays of the
triangulated points, triangulation from every registered view); bundle adjustment ends
it:

* ``"ray-point"``: :func:`core.sfm.bundle.ray_point_ba`;
* ``"reprojection"``: :func:`core.sfm.reprojection_ba.reprojection_ba`, the rays of each
  camera (views with equal models share one) clustered into central clusters;
* ``"both"``: both from the same linear start, side by side (experiment E8); the
  reconstruction keeps the re-projection result, the ray–point one is in ``bundles``;
* ``"none"``: the linear reconstruction.

Two views of a plane by central cameras fit two motions exactly: the reconstruction
warns (a third view tells them apart).

Frames: the world is view 0's model frame; ``R[v], t[v]`` map view v's model frame into
it (``X = R X_v + t``). When both cameras of the first pair are central the scale is
unknown: ``‖t_1‖ = 1`` and the BAs hold it (``scale_known`` False) unless a further view
is non-central: its pose is then a similarity (pose and scale, refined on its rays) and
the world is rescaled to metric. Both BAs' residuals are ≈ px of the original images
(each ray's pixel scale, :func:`core.sfm.start.pixel_scale`), so they refine the scale
wherever a camera observes it.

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

from core.jobs import Reporter
from core.models.base import CameraModel

from .bundle import ray_point_ba
from .errors import SfmError
from .motion import RelativeMotion
from .reprojection_ba import cluster_views, reprojection_ba
from .start import (MIN_POSE_POINTS, flatness, linear_start, observation_rays,
                    observation_scales)

BA_MODES = ("ray-point", "reprojection", "both", "none")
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


def _same(a: CameraModel, b: CameraModel) -> bool:
    if a is b:
        return True
    try:
        return bool(a == b)
    except (TypeError, ValueError):            # array fields without an elementwise bool
        return False


def camera_groups(models: Sequence[CameraModel]) -> np.ndarray:
    """(V,) int: per view the first view with an equal model (views of one camera)."""
    return np.array([next(k for k in range(v + 1) if _same(models[k], m))
                     for v, m in enumerate(models)])


def _ray_ids(models, view: np.ndarray, pixel: np.ndarray) -> np.ndarray:
    """(M,) ray id per observation: one per pixel of one camera."""
    cam = camera_groups(models)[view].astype(float)
    return np.unique(np.column_stack([cam, pixel]), axis=0, return_inverse=True)[1].ravel()


def _adjust(models, obs, pixel, R, t, X, used, mode, scale_free, loss, f_scale, cancel, rep,
            ray=None):
    """Bundle adjustments of ``mode`` from the linear start: name → BundleResult; ray (M,)
    ray ids to refine the rays in the ray–point BA, or None; pixel (M, 2): the tracks'."""
    views = np.flatnonzero(np.isfinite(R).all((1, 2)))
    vmap = np.full(len(R), -1)
    vmap[views] = np.arange(len(views))
    keep = np.flatnonzero(np.isfinite(X).all(1))
    pmap = np.full(len(X), -1)
    pmap[keep] = np.arange(len(keep))
    rows = np.flatnonzero(used)
    v, p = vmap[obs.view[rows]], pmap[obs.point[rows]]
    args = (v, p, obs.A[rows], obs.B[rows], R[views], t[views], X[keep])
    opts = dict(loss=loss, f_scale=f_scale, cancel=cancel, pixel_scale=observation_scales(models, obs, pixel, rows),
                fix_scale=scale_free)
    out = {}
    if mode in ("ray-point", "both"):
        out["ray-point"] = ray_point_ba(*args, refine_rays=ray is not None,
                                        ray=None if ray is None else ray[rows], **opts)
        rep.step("ray-point bundle adjustment")
    if mode in ("reprojection", "both"):
        oc = cluster_views(v, obs.A[rows], obs.B[rows], camera_groups(models)[views])
        out["reprojection"] = reprojection_ba(*args, clusters=oc, **opts)
        rep.step("re-projection bundle adjustment")
    return out, views, keep


def reconstruct(models: Sequence[CameraModel], tracks: Tracks, *, ba: str = "ray-point",
                loss: str = "linear", f_scale: float = 1.0, refine_rays: bool = False,
                seed: int = 0, progress=None, cancel=None) -> Reconstruction:
    """Reconstruct the scene and the views' poses from matched observations (module
    docstring). models: one calibrated model per view (views may share one); tracks:
    the matches; ba: one of :data:`BA_MODES`; loss, f_scale: the BAs' robust loss and
    its scale; refine_rays: the ray–point BA refines every ray (a pixel of one camera:
    views with equal models) seen from two views or more (``bundles["ray-point"]``
    .ray_origins, .ray_directions);
    seed: RANSAC's. Raises SfmError on bad input or too few matches.
    """
    if ba not in BA_MODES:
        raise SfmError(f"unknown bundle adjustment {ba!r}; known: {', '.join(BA_MODES)}")
    if not isinstance(tracks, Tracks):
        raise SfmError("tracks must be a Tracks(view, point, pixel)")
    obs = observation_rays(models, tracks.view, tracks.point, tracks.pixel)
    n_ba = {"both": 2, "none": 0}.get(ba, 1)
    rep = Reporter(progress, cancel, total=1 + n_ba)
    rep.check()
    start = linear_start(models, obs, seed)
    rep.step("linear start: motion, poses, triangulation")
    R, t, registered, X = start.R, start.t, start.registered, start.points
    motion, scale_known, warnings = start.motion, start.scale_known, list(start.warnings)
    if (~obs.ok).any():
        warnings.insert(0, f"{int((~obs.ok).sum())} observations have no ray and are ignored")
    used = start.use & registered[obs.view] & np.isfinite(X[obs.point]).all(1)
    if np.isfinite(X).all(1).sum() < MIN_POSE_POINTS:
        raise SfmError("fewer than 6 points could be triangulated")
    bundles, Rf, tf, Xf, adjusted = {}, R.copy(), t.copy(), X.copy(), None
    if n_ba:
        ray = _ray_ids(models, tracks.view, tracks.pixel) if refine_rays else None
        bundles, views, keep = _adjust(models, obs, tracks.pixel, R, t, X, used, ba,
                                       not scale_known, loss, f_scale, cancel, rep, ray)
        final = bundles["reprojection" if ba != "ray-point" else "ray-point"]
        Rf[views], tf[views], Xf[keep] = final.R, final.t, final.points
        adjusted = np.isin(np.arange(len(X)), keep)
    if registered.sum() == 2 and all(models[v].kind == "central" for v in (0, 1)) \
            and flatness(Xf) < PLANAR:
        warnings.append("the points are nearly coplanar and seen by two central views: two "
                        "motions fit a plane exactly; add a view or off-plane points")
    n_obs = np.bincount(obs.point[used], minlength=len(obs.ids))
    return Reconstruction(Rf, tf, Xf, obs.ids, n_obs, registered, R, t, X, motion, scale_known,
                          used, bundles, adjusted, tuple(warnings))
