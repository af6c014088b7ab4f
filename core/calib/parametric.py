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

import time
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix, hstack

from core.calib import pose
from core.calib.determinacy import parametric_warnings
from core.calib.errors import CalibrationError
from core.calib.pose import INVISIBLE_PX
from core.calib.record import ParametricRecord
from core.calib.result import Calibration
from core.calib.uncertainty import parameter_covariance
from core.errors import RaycalError
from core.geometry import pose_vectors, poses_from_vectors
from core.jobs import Cancelled, Reporter, is_cancelled
from core.matches import MatchSet, observation_weights
from core.models import FisheyeModel, PinholeModel, UnifiedModel
from core.models.base import ModelError

PARAMETRIC_MODELS = ("pinhole", "fisheye", "unified")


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


def pose_from_model(model, pixels: np.ndarray, points: np.ndarray,
                    refine: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Pose (R (3,3), t (3,)) of one target image seen by a frozen central model:
    :func:`core.calib.pose.pose_from_model` with the plain policy, at least 4 points on
    rays, refined by reprojection when ``refine``. Raises CalibrationError."""
    return pose.pose_from_model(model, pixels, points, min_points=4, reproject=refine)


# --- initialisation -------------------------------------------------------------------
def _base_model(name: str, f: float, size) -> object:
    w, h = size
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    if name == "pinhole":
        return PinholeModel(fx=f, fy=f, cx=cx, cy=cy, image_size=size)
    if name == "fisheye":
        return FisheyeModel(fx=f, fy=f, cx=cx, cy=cy, k1=0.0, k2=0.0, k3=0.0, k4=0.0, image_size=size)
    if name == "unified":
        return UnifiedModel(xi=1.0, fx=f, fy=f, cx=cx, cy=cy, image_size=size)
    raise CalibrationError(f"unknown parametric model {name!r}; choose one of {', '.join(PARAMETRIC_MODELS)}")


def _init_opencv_pinhole(obs: Observations, size):
    if not np.allclose(obs.points[:, 2], 0.0):
        return None
    objs = [obs.of(k)[1].astype(np.float32) for k in range(len(obs.image_ids))]
    imgs = [obs.of(k)[0].astype(np.float32) for k in range(len(obs.image_ids))]
    if min(len(o) for o in objs) < 6:
        return None
    try:
        _, K, dist, rvecs, tvecs = cv2.calibrateCamera(objs, imgs, tuple(size), None, None)
    except cv2.error:
        return None
    try:
        model = PinholeModel.from_opencv(K, dist.ravel(), size)
    except ModelError:
        return None
    R = np.stack([cv2.Rodrigues(r)[0] for r in rvecs])
    t = np.stack([tv.ravel() for tv in tvecs]).astype(float)
    return model, R, t


def _init_by_focal_search(name: str, obs: Observations, size, n_probe: int = 3):
    """Distortion-free model; focal from a log-spaced search scored on the ``n_probe``
    images with the most points, then every image posed against the best model's rays."""
    w, h = size
    counts = np.bincount(obs.image_index, minlength=len(obs.image_ids))
    probe = np.argsort(-counts)[:n_probe]
    best = None
    for f in np.geomspace(0.15, 3.0, 12) * max(w, h):
        model = _base_model(name, f, size)
        cost = 0.0
        try:
            for k in probe:
                px, X = obs.of(k)
                R, t = pose_from_model(model, px, X, refine=False)
                e = np.linalg.norm(model.project(X @ R.T + t) - px, axis=1)
                cost += np.median(np.where(np.isfinite(e), e, INVISIBLE_PX))
        except (RaycalError, np.linalg.LinAlgError):
            continue
        if best is None or cost < best[0]:
            best = (cost, model)
    if best is None:
        raise CalibrationError(f"could not initialise the {name} model: no focal length "
                                "gave poses for the images")
    return best[1], *poses_for(best[1], obs)


def poses_for(model, obs: Observations) -> tuple[np.ndarray, np.ndarray]:
    """Every image of ``obs`` posed against a frozen model: R (K,3,3), t (K,3)."""
    poses = [pose_from_model(model, *obs.of(k), refine=False) for k in range(len(obs.image_ids))]
    return np.stack([p[0] for p in poses]), np.stack([p[1] for p in poses])


# --- bundle adjustment -------------------------------------------------------------------
def bundle_reprojection(model, obs: Observations, R, t, *, loss="linear", f_scale=1.0,
                        fix_model=False, max_nfev=300, cancel=None):
    """Minimise Σ w²‖project(R_k X + t_k) − q‖² over model parameters and poses
    (w: ``obs.weights``, 1 when None).

    Returns (model, R (K,3,3), t (K,3), scipy result). The Jacobian is sparse: each
    observation depends on the model parameters and on its own image's 6 pose
    parameters. ``fix_model`` refines the poses only. Tolerances are tight (noise-free
    data converge to ~1e-12 px); ``max_nfev`` bounds the work in flat valleys such as
    the unified model's ξ–focal–k1 trade-off.
    """
    p0 = model.params()
    npar = 0 if fix_model else len(p0)
    K = len(obs.image_ids)
    x0 = np.concatenate([p0[:npar], pose_vectors(R, t).ravel()])

    def unpack(x):
        m = model if fix_model else model.with_params(x[:npar])
        Rk, tk = poses_from_vectors(x[npar:])
        return m, Rk, tk

    w = None if obs.weights is None else np.asarray(obs.weights, float)[:, None]

    def residual(x):
        if is_cancelled(cancel):
            raise Cancelled("cancelled")
        try:
            m, Rk, tk = unpack(x)
        except ModelError:
            return np.full(2 * len(obs.pixels), INVISIBLE_PX)
        r = m.project(transform(Rk, tk, obs.image_index, obs.points)) - obs.pixels
        r[~np.isfinite(r)] = INVISIBLE_PX
        return (r if w is None else r * w).ravel()

    n = len(obs.pixels)
    cols_pose = npar + 6 * obs.image_index          # (n,) first pose column of each obs
    dense = 2 * n * (npar + 6 * K) <= 2e7

    def jac(x, r0=None):
        """Forward differences: one evaluation per model parameter, six for all poses
        at once (each observation depends on one pose only)."""
        r0 = residual(x) if r0 is None else r0
        blocks = []
        for i in range(npar):
            h = 1e-7 * max(abs(x[i]), 1e-2)
            xi = x.copy()
            xi[i] += h
            blocks.append((residual(xi) - r0) / h)
        pose_cols = np.empty((2 * n, 6))
        for j in range(6):
            h = 1e-7 * max(np.abs(x[npar + j::6]).max(), 1e-2) if K else 1e-7
            xj = x.copy()
            xj[npar + j::6] += h
            pose_cols[:, j] = (residual(xj) - r0) / h
        rows = np.arange(2 * n)
        obs_of_row = rows // 2
        if dense:
            J = np.zeros((2 * n, npar + 6 * K))
            if npar:
                J[:, :npar] = np.column_stack(blocks)
            for j in range(6):
                J[rows, cols_pose[obs_of_row] + j] = pose_cols[:, j]
            return J
        P = coo_matrix((pose_cols.ravel(), (np.repeat(rows, 6),
                        (cols_pose[obs_of_row][:, None] + np.arange(6)).ravel() - npar)),
                       shape=(2 * n, 6 * K))
        return hstack([np.column_stack(blocks), P]).tocsr() if npar else P.tocsr()

    sol = least_squares(residual, x0, jac=jac, method="trf", loss=loss, f_scale=f_scale,
                        x_scale="jac", max_nfev=max_nfev, tr_solver="exact" if dense else "lsmr",
                        ftol=1e-12, xtol=1e-12, gtol=1e-12)
    m, Rk, tk = unpack(sol.x)
    return m, Rk, tk, sol


def reprojection_residuals(model, obs: Observations, R, t) -> np.ndarray:
    """(N, 2) px, projected minus observed; NaN where the model cannot image the point."""
    return model.project(transform(R, t, obs.image_index, obs.points)) - obs.pixels


def initialise(name: str, obs: Observations, size):
    """(model, R, t) initial guess for parametric model ``name``."""
    if name == "pinhole":
        got = _init_opencv_pinhole(obs, size)
        if got is not None:
            return got
    return _init_by_focal_search(name, obs, size)


def fit_parametric(name: str, obs: Observations, size, *, init=None, loss="linear",
                   f_scale=1.0, reporter: Reporter | None = None):
    """Initialise and refine; returns (model, R, t, scipy result)."""
    model, R, t = init if init is not None else initialise(name, obs, size)
    if reporter:
        reporter.step(f"{name}: initialised")
    # first the poses alone (cheap, robust), then everything
    model, R, t, _ = bundle_reprojection(model, obs, R, t, fix_model=True, loss=loss,
                                         f_scale=f_scale, cancel=reporter and reporter.cancel)
    model, R, t, sol = bundle_reprojection(model, obs, R, t, loss=loss, f_scale=f_scale,
                                           cancel=reporter and reporter.cancel)
    if reporter:
        reporter.step(f"{name}: bundle adjustment done")
    return model, R, t, sol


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
    model, R, t, sol = fit_parametric(name, obs, size, init=init, loss=loss, f_scale=f_scale,
                                      reporter=rep)
    res = reprojection_residuals(model, obs, R, t)
    cov = parameter_covariance(sol, n_model=len(model.params()))
    warnings = list(cov.warnings(model.param_names))
    warnings += parametric_warnings(model, R, t, obs.points, cov.std(), size,
                                    n_residuals=sol.fun.size, n_params=sol.x.size)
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
