"""Parametric baselines: pinhole + Brown–Conrady, Kannala–Brandt fisheye, unified sphere model.

Each is fitted to the same match set as the generic models, by the same kind of
refinement: a reprojection bundle adjustment (scipy ``least_squares`` on a sparse
Jacobian) over the model parameters and one pose per image. Initialisation comes
from OpenCV where it applies (``cv2.calibrateCamera`` for the pinhole model on
planar targets), otherwise from a search over the focal length of the model's
distortion-free form, each image posed against the model's rays (``core.calib.pose``).

Synopsis::

    calib = calibrate_parametric(matches, "fisheye", image_size=(w, h))
    calib.model            # a FisheyeModel in the camera frame
    calib.rms_px()

Frames: the model frame is the camera frame (centre at the origin, z forward);
``calib.R[k], calib.t[k]`` map image k's target into it.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import cv2
import numpy as np

from core.calib import pose
from core.calib.determinacy import parametric_warnings
from core.calib.errors import CalibrationError
from core.calib.lm import LMFit, levenberg_marquardt
from core.calib.names import PARAMETRIC_MODELS
from core.calib.pose import INVISIBLE_PX
from core.calib.record import ParametricRecord
from core.calib.result import Calibration
from core.calib.uncertainty import schur_covariance
from core.errors import RaycalError
from core.jobs import Reporter
from core.matches import MatchSet, observation_weights
from core.models import FisheyeModel, PinholeModel, UnifiedModel
from core.models.base import ModelError
from core.threads import blas_threads



@dataclass(frozen=True)
class Observations:
    """All active observations of the accepted images, stacked.

    image_ids: (K,) ids; pixels (N, 2) px; points (N, 3) target coordinates;
    image_index (N,) index into image_ids; rows (N,) index of the point inside its
    ImageMatches (so results can be written back); weights (N,) multiply each
    observation's pixel residual (None: all 1).
    """

    image_ids: tuple[str, ...]
    pixels: np.ndarray
    points: np.ndarray
    image_index: np.ndarray
    rows: np.ndarray
    weights: np.ndarray | None = None

    @classmethod
    def from_matches(cls, matches: MatchSet, exclude=(), weighted: bool = True) -> "Observations":
        """The accepted images' active observations. weighted: each observation carries
        :func:`core.matches.observation_weights` (1/σ relative to the image's median σ,
        1 where σ is unknown); the corners that rule gives weight 0 (refinement unstable)
        are left out of the fit. weighted=False: every active observation, weight 1."""
        ids, px, X, idx, rows, ws = [], [], [], [], [], []
        for im in matches.accepted():
            if im.image_id in exclude:
                continue
            w = observation_weights(im) if weighted else np.ones(len(im))
            m = im.active_mask & (w > 0)
            if not m.any():
                continue
            k = len(ids)
            ids.append(im.image_id)
            px.append(im.pixels[m])
            X.append(im.points[m])
            idx.append(np.full(m.sum(), k))
            rows.append(np.flatnonzero(m))
            ws.append(w[m])
        if not ids:
            raise CalibrationError("no accepted image with points to calibrate from")
        w = np.concatenate(ws)
        return cls(tuple(ids), np.concatenate(px), np.concatenate(X),
                   np.concatenate(idx), np.concatenate(rows),
                   None if np.all(w == 1.0) else w)

    def of(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        m = self.image_index == k
        return self.pixels[m], self.points[m]


# --- poses --------------------------------------------------------------------------
def transform(R: np.ndarray, t: np.ndarray, index: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Target points X (N,3) into the model frame with per-observation pose ``index``."""
    return np.einsum("nij,nj->ni", R[index], X) + t[index]


# --- initialisation -------------------------------------------------------------------
def _base_model(name: str, f: float, size, xi: float = 1.0) -> object:
    w, h = size
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    if name == "pinhole":
        return PinholeModel(fx=f, fy=f, cx=cx, cy=cy, image_size=size)
    if name == "fisheye":
        return FisheyeModel(fx=f, fy=f, cx=cx, cy=cy, k1=0.0, k2=0.0, k3=0.0, k4=0.0, image_size=size)
    if name == "unified":
        return UnifiedModel(xi=xi, fx=f, fy=f, cx=cx, cy=cy, image_size=size)
    raise CalibrationError(f"unknown parametric model {name!r}; choose one of {', '.join(PARAMETRIC_MODELS)}")


def _init_zhang_pinhole(obs: Observations, size):
    """Distortion-free pinhole start on a planar target (Z = 0): Zhang's closed-form
    camera matrix from the boards' homographies (``cv2.initCameraMatrix2D``), each
    board posed by IPPE (``cv2.solvePnP``). None when it does not apply."""
    if not np.allclose(obs.points[:, 2], 0.0):
        return None
    views = [obs.of(k) for k in range(len(obs.image_ids))]
    if min(len(q) for q, _ in views) < 6:
        return None
    objs = [X.astype(np.float32) for _, X in views]
    imgs = [q.astype(np.float32) for q, _ in views]
    try:
        K = cv2.initCameraMatrix2D(objs, imgs, tuple(size))
        model = PinholeModel.from_opencv(K, None, size)
        poses = [cv2.solvePnP(X, q, K, None, flags=cv2.SOLVEPNP_IPPE) for X, q in zip(objs, imgs)]
    except (cv2.error, ModelError):
        return None
    if not all(p[0] for p in poses):
        return None
    R = np.stack([cv2.Rodrigues(p[1])[0] for p in poses])
    t = np.stack([p[2].ravel() for p in poses]).astype(float)
    return model, R, t


#: ξ values of the unified model's start scan: ellipse/hyperbola, parabola, wide fisheye
XI_STARTS = (0.5, 1.0, 1.5)


def scan_starts(name: str, obs: Observations, size, n_probe: int = 3) -> list:
    """Distortion-free starts [(score px, model)], best first: focal lengths log-spaced
    over 0.15–3 × the image size (and for the unified model ξ over :data:`XI_STARTS`),
    each scored by the summed median reprojection error of the ``n_probe`` images
    with the most points, posed linearly on the model's rays."""
    counts = np.bincount(obs.image_index, minlength=len(obs.image_ids))
    probe = [obs.of(k) for k in np.argsort(-counts)[:n_probe]]
    px = np.concatenate([p for p, _ in probe])
    xis = XI_STARTS if name == "unified" else (1.0,)
    starts = []
    for xi in xis:
        for f in np.geomspace(0.15, 3.0, 8) * max(size):
            model = _base_model(name, f, size, xi)
            o, d = model.unproject(px)
            cost, at = 0.0, 0
            try:
                for q, X in probe:
                    sl = slice(at, at + len(q))
                    at += len(q)
                    R, t = _linear_pose(o[sl], d[sl], X)
                    e = np.linalg.norm(model.project(X @ R.T + t) - q, axis=1)
                    cost += np.median(np.where(np.isfinite(e), e, INVISIBLE_PX))
            except (RaycalError, np.linalg.LinAlgError):
                continue
            starts.append((cost, xi, model))
    if not starts:
        raise CalibrationError(f"could not initialise the {name} model: no focal length "
                                "gave poses for the images")
    starts.sort(key=lambda s: s[0])
    return [(c, m) for c, _, m in starts]


def _linear_pose(o, d, X):
    ok = np.isfinite(d).all(axis=1)
    if ok.sum() < 4:
        raise CalibrationError("too few of the image's points lie where the model has rays")
    return pose.pose_from_rays(o[ok], d[ok], X[ok], "central", refine=False)


def poses_for(model, obs: Observations) -> tuple[np.ndarray, np.ndarray]:
    """Every image of ``obs`` posed linearly against a frozen model's rays: R (K,3,3),
    t (K,3). Raises CalibrationError (or another RaycalError) when one cannot be."""
    o, d = model.unproject(obs.pixels)
    poses = [_linear_pose(o[m], d[m], obs.points[m])
             for m in (obs.image_index == k for k in range(len(obs.image_ids)))]
    return np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses])


class GammaUnified:
    """A unified model seen by the optimiser through γ = f / (1 + ξ) instead of f.

    Along Mei's ξ–focal valley the image near the axis keeps f / (1 + ξ): with γ in
    place of (fx, fy) — and of the skew, a length in px like them — a step in ξ no
    longer drags the focal lengths, so the valley's main direction becomes a
    coordinate axis. params(): (ξ, γx, γy, cx, cy, k1, k2, p1, p2, skew / (1 + ξ)),
    without the last when ``fit_skew`` is False (the skew then stays at the model's, px);
    project / project_jacobian as the wrapped model's, the Jacobian mapped by the
    chain rule.
    """

    #: the entries of UnifiedModel.param_names that scale with 1 + ξ (fx, fy, skew)
    SCALED = [1, 2, 9]

    def __init__(self, model: UnifiedModel, fit_skew: bool = True):
        self.model, self.fit_skew = model, fit_skew
        self.n = len(model.param_names) - (0 if fit_skew else 1)
        self.scaled = self.SCALED if fit_skew else self.SCALED[:2]

    def params(self) -> np.ndarray:
        p = self.model.params().copy()
        p[self.scaled] /= 1.0 + p[0]
        return p[:self.n]

    def with_params(self, v) -> "GammaUnified":
        p = np.r_[np.asarray(v, dtype=float), self.model.params()[self.n:]]
        p[self.scaled] *= 1.0 + p[0]
        return GammaUnified(self.model.with_params(p), self.fit_skew)

    def project(self, points):
        return self.model.project(points)

    def project_jacobian(self, points):
        uv, JX, Jp = self.model.project_jacobian(points)
        p, k = self.model.params(), self.scaled
        Jq = Jp.copy()
        Jq[:, :, 0] += Jp[:, :, k] @ (p[k] / (1.0 + p[0]))      # ∂f/∂ξ = γ at fixed γ
        Jq[:, :, k] *= 1.0 + p[0]
        return uv, JX, Jq[:, :, :self.n]

    def model_schur(self, S: np.ndarray) -> np.ndarray:
        """The reduced normal matrix S (10, 10) of these parameters (skew fitted) in the
        wrapped model's ``param_names`` coordinates: Aᵀ S A, A = ∂params()/∂model.params()."""
        p = self.model.params()
        A = np.eye(len(p))
        A[self.SCALED, self.SCALED] = 1.0 / (1.0 + p[0])
        A[self.SCALED, 0] = -p[self.SCALED] / (1.0 + p[0]) ** 2
        return A.T @ S @ A


# --- bundle adjustment -------------------------------------------------------------------
def bundle_reprojection(model, obs: Observations, R, t, *, loss="linear", f_scale=1.0,
                        fix_model=False, max_iter=300, fit_skew=True, cancel=None) -> LMFit:
    """Minimise Σ w²‖project(R_k X + t_k) − q‖² over model parameters and poses
    (w: ``obs.weights``, 1 when None) by :func:`core.calib.lm.levenberg_marquardt`
    (analytic Jacobians, Schur complement on the model parameters, returned in the
    model's ``param_names`` coordinates). ``fix_model`` refines the poses only;
    ``fit_skew`` False keeps a unified model's skew (its Schur complement is still over
    every parameter, skew included, at the optimum). Tolerances are tight (noise-free
    data converge to ~1e-12 px); ``max_iter`` bounds the work in flat valleys such as
    the unified model's ξ–focal–k1 trade-off."""
    kw = dict(weights=obs.weights, loss=loss, f_scale=f_scale, cancel=cancel)
    if not isinstance(model, UnifiedModel):
        return levenberg_marquardt(model, obs.pixels, obs.points, obs.image_index, R, t,
                                   fix_model=fix_model, max_iter=max_iter, **kw)
    fit = levenberg_marquardt(GammaUnified(model, fit_skew), obs.pixels, obs.points,
                              obs.image_index, R, t, fix_model=fix_model, max_iter=max_iter, **kw)
    if fix_model:
        return dataclasses.replace(fit, model=fit.model.model)
    if not fit_skew:                   # the normal equations over every parameter, no step
        fit = dataclasses.replace(fit, schur=levenberg_marquardt(
            GammaUnified(fit.model.model), obs.pixels, obs.points, obs.image_index, fit.R,
            fit.t, max_iter=0, **kw).schur, model=GammaUnified(fit.model.model))
    return dataclasses.replace(fit, model=fit.model.model, schur=fit.model.model_schur(fit.schur))


def reprojection_residuals(model, obs: Observations, R, t) -> np.ndarray:
    """(N, 2) px, projected minus observed (the image nearest the observed pixel, for a
    model imaging a point several times); NaN where the model cannot image the point."""
    return model.project_observed(transform(R, t, obs.image_index, obs.points),
                            obs.pixels) - obs.pixels


def initialise(name: str, obs: Observations, size) -> tuple[list, bool]:
    """(starts [(model, R, t)], whether their poses are already reprojection poses) for
    parametric model ``name``: Zhang's for a pinhole
    camera on a planar target, else the best of :func:`scan_starts` — for the
    unified model the best of each ξ of :data:`XI_STARTS` (its ξ–focal–k1 valley has
    several basins)."""
    if name == "pinhole":
        got = _init_zhang_pinhole(obs, size)
        if got is not None:
            return [got], True
    picked, seen = [], set()
    for _, model in scan_starts(name, obs, size):
        key = getattr(model, "xi", None)
        if key in seen:
            continue
        try:
            picked.append((model, *poses_for(model, obs)))
            seen.add(key)
        except (RaycalError, np.linalg.LinAlgError):
            continue
    if not picked:
        raise CalibrationError(f"could not initialise the {name} model: no start posed "
                                "every image")
    return picked, False


def skew_supported(fit: LMFit) -> bool:
    """Whether a unified fit's skew earns its parameter (BIC): fitting it must lower χ²
    by at least ln n (n: residual entries), which near the optimum is (s / σ_s)² ≥ ln n,
    σ_s its standard error. False too when the data leave the skew undetermined."""
    i = UnifiedModel.param_names.index("skew")
    dof = fit.n_res - len(fit.model.params()) - 6 * len(fit.R)
    var = schur_covariance(fit.schur, 2.0 * fit.cost, dof).matrix[i, i]
    return bool(var > 0 and fit.model.skew ** 2 >= np.log(fit.n_res) * var)


#: iterations each start of a multi-start fit gets before the best one is finished
RESTART_ITERS = 100
#: iterations of the poses-only refinement that precedes the full one
POSE_ITERS = 5


def fit_parametric(name: str, obs: Observations, size, *, init=None, loss="linear",
                   f_scale=1.0, reporter: Reporter | None = None) -> LMFit:
    """Initialise (``init``: one start (model, R, t), else :func:`initialise`) and refine:
    the poses alone first unless the start's are reprojection poses (:data:`POSE_ITERS`
    iterations, cheap, robust), then everything; with several starts each is
    refined for :data:`RESTART_ITERS` iterations and the lowest cost finished. A unified
    fit whose skew the data do not support (:func:`skew_supported`) is refitted with
    zero skew."""
    starts, posed = ([init], False) if init is not None else initialise(name, obs, size)
    if reporter:
        reporter.step(f"{name}: initialised")
    kw = dict(loss=loss, f_scale=f_scale, cancel=reporter and reporter.cancel)
    fits = []
    for model, R, t in starts:
        if not posed:
            fit = bundle_reprojection(model, obs, R, t, fix_model=True, max_iter=POSE_ITERS, **kw)
            R, t = fit.R, fit.t
        fits.append(bundle_reprojection(model, obs, R, t,
                                        max_iter=300 if len(starts) == 1 else RESTART_ITERS, **kw))
    fit = min(fits, key=lambda f: f.cost)
    if len(starts) > 1:
        fit = bundle_reprojection(fit.model, obs, fit.R, fit.t, **kw)
    if isinstance(fit.model, UnifiedModel) and not skew_supported(fit):
        fit = bundle_reprojection(dataclasses.replace(fit.model, skew=0.0), obs, fit.R, fit.t,
                                  fit_skew=False, **kw)
    if reporter:
        reporter.step(f"{name}: bundle adjustment done")
    return fit


def calibrate_parametric(matches: MatchSet, name: str, *, image_size=None, exclude=(),
                         robust: bool = False, init_model=None, weighted: bool = True,
                         progress=None, cancel=None):
    """Fit parametric model ``name`` ("pinhole", "fisheye", "unified") to a match set.

    Returns a :class:`core.calib.result.Calibration` in the camera frame with
    reprojection residuals per image, the parameter covariance and warnings in
    ``record``/``warnings`` (see :mod:`core.calib.uncertainty`). ``init_model`` (a model
    of the same class) replaces the initial search, e.g. for cross-validation folds.
    weighted: residuals weighted by the corners' uncertainty, unstable corners left out
    (:meth:`Observations.from_matches`; the rule: docs/algorithms.md, "Corner uncertainty").
    """
    if name not in PARAMETRIC_MODELS:
        raise CalibrationError(f"unknown parametric model {name!r}; choose one of {', '.join(PARAMETRIC_MODELS)}")
    size = tuple(image_size or matches.image_size or ())
    if len(size) != 2:
        raise CalibrationError("the image size is unknown; give image_size")
    t0 = time.perf_counter()
    rep = Reporter(progress, cancel, total=2)
    obs = Observations.from_matches(matches, exclude, weighted)
    if len(obs.image_ids) < 2:
        raise CalibrationError(f"{name} calibration needs at least 2 images, got {len(obs.image_ids)}")
    loss, f_scale = ("soft_l1", 1.0) if robust else ("linear", 1.0)
    init = None
    if init_model is not None:
        try:
            init = (init_model, *poses_for(init_model, obs))
        except (RaycalError, np.linalg.LinAlgError):
            init = None
    with blas_threads(9 + 6 * len(obs.image_ids)):        # ≤ 9 intrinsics, 6 per pose
        fit = fit_parametric(name, obs, size, init=init, loss=loss, f_scale=f_scale,
                             reporter=rep)
    model, R, t = fit.model, fit.R, fit.t
    res = reprojection_residuals(model, obs, R, t)
    n_params = len(model.params()) + 6 * len(obs.image_ids)
    cov = schur_covariance(fit.schur, _weighted_rss(res, obs), fit.n_res - n_params)
    warnings = list(cov.warnings(model.param_names))
    warnings += parametric_warnings(model, R, t, obs.points, cov.std(), size,
                                    n_residuals=fit.n_res, n_params=n_params)
    n_bad = int((~np.isfinite(res).all(axis=1)).sum())
    if n_bad:
        warnings.append(f"{n_bad} observations fall outside the {name} model's valid domain")
    sizes = {im.image_id: len(im) for im in matches.images.values()}
    return Calibration(
        model=model, frame="camera", image_ids=obs.image_ids, R=R, t=t,
        residuals_px=_per_image(res, obs, sizes), ray_point=_per_image(
            _ray_point(model, obs, R, t), obs, sizes),
        outliers={i: np.zeros(sizes[i], bool) for i in obs.image_ids},
        used=_per_image(np.ones(len(obs.pixels), bool), obs, sizes),
        steps=(), warnings=tuple(warnings), time_s=time.perf_counter() - t0,
        record=ParametricRecord(cov.matrix, cov.sigma, len(model.params()),
                                tuple(model.param_names)))


def _weighted_rss(res: np.ndarray, obs: Observations) -> float:
    """Σ of the squared weighted residual entries (px²), INVISIBLE_PX where NaN."""
    r = np.where(np.isfinite(res), res, INVISIBLE_PX)
    if obs.weights is not None:
        r = r * obs.weights[:, None]
    return float(np.sum(r * r))


def _per_image(a: np.ndarray, obs: Observations, sizes: dict) -> dict:
    """Stacked per-observation values → image id → array over all the image's N points
    (NaN, or False for masks, where the point was not used)."""
    out = {}
    for k, i in enumerate(obs.image_ids):
        m = obs.image_index == k
        full = (np.zeros((sizes[i],) + a.shape[1:], bool) if a.dtype == bool
                else np.full((sizes[i],) + a.shape[1:], np.nan))
        full[obs.rows[m]] = a[m]
        out[i] = full
    return out


def _ray_point(model, obs, R, t) -> np.ndarray:
    """(N,) distance (target units) of each transformed target point to its pixel's ray."""
    o, d = model.unproject(obs.pixels)
    X = transform(R, t, obs.image_index, obs.points) - o
    return np.linalg.norm(X - (X * d).sum(1, keepdims=True) * d, axis=1)
