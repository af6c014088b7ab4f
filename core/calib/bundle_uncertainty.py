"""Projection uncertainty of a whole bundle adjustment, the gauge fixed by the boards
(mrcal's method for its splined model), for the smooth generic model and parametric ones.

The unknowns x = [θ (p): a :class:`core.models.SplineModel`'s control points
(flattened (ny, nx, 2), px) or a parametric model's ``params()``; per image k a rotation
perturbation δ_k (3, rad: R_k → exp([δ_k]×) R_k) and a translation t_k (3); for a
spline also its parametric base's θ_b]. J_o (2N, ·) is the observations' weighted
Jacobian, n the weighted observation noise (σ² each, σ from the residuals).

* parametric: Σ_x = σ² (J_oᵀJ_o)⁺, σ² = RSS / (2N − p − 6K) (:func:`bundle_covariance`);
* spline (:func:`spline_covariance`): its calibration has two stages on the same data,
  the parametric start (δθ_b = M n, its bundle linearised) and the spline's bundle
  with the base fixed and a noise-free penalty J_r (:func:`core.calib.spline_bundle.
  regulariser`), δx = A⁻¹J_oᵀ(n − J_b δθ_b), A = J_oᵀJ_o + J_rᵀJ_r; Σ = σ² G Gᵀ of that
  linear response G, σ² = RSS / (2N − tr(A⁻¹J_oᵀJ_o)) (the penalised fit's effective
  parameter count). The penalty pulls the correction to the base where the data are
  thin: there the model's uncertainty is its start's, which a fixed base would miss.

The spline's control points and the poses share a freedom the data hardly fix (a
rotation absorbed by the correction's linear part and undone by every pose): a point
fixed in the camera frame would show that freedom as uncertainty. As mrcal does, the
query point X (the ray of a pixel at ``distance``, camera frame) is fixed to the boards
instead: x_k = R_kᵀ(X − t_k) in each board's frame, and the perturbed solution sees it
at X' = mean_k(R_k' x_k + t_k'), projected by the perturbed model; the covariance of
that pixel is J_q Σ_x J_qᵀ, J_q = d project'(X') / dx. A rotation of the camera against
all the boards leaves it unchanged. ξ and the spline's domain, refitted with the start,
are taken as fixed (second order).

Synopsis::

    cov = spline_covariance(cal.model, obs, cal.R, cal.t, cal.record.smoothness)
    umap = frames_uncertainty(cal.model, cov, cal.R, cal.t, step=16, distance=2.0)
    umap.std_px   # (H', W') px, NaN where the model has no ray
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.calib.parametric import bundle_reprojection, poses_for
from core.calib.spline_bundle import regulariser
from core.calib.uncertainty import UncertaintyMap, projection_jacobian
from core.geometry import skew
from core.models import SplineModel

#: observations per chunk of the normal equations (bounds the dense Jacobian's size)
CHUNK = 2048
#: relative eigenvalue of the scaled normal matrix below which a direction is dropped
PINV_RTOL = 1e-12


@dataclass(frozen=True)
class BundleCovariance:
    """matrix (p + 6K, p + 6K): covariance of the bundle's unknowns (module docstring);
    n_model: p; sigma: noise σ px (from the residuals); p_eff: effective parameters;
    n_base: a spline's base parameters θ_b, the last n_base unknowns (0: none)."""

    matrix: np.ndarray
    n_model: int
    sigma: float
    p_eff: float
    n_base: int = 0


def model_jacobians(model, P: np.ndarray):
    """(pixels (N, 2), ∂pixel/∂θ (N, 2, p), ∂pixel/∂P (N, 2, 3)) at camera-frame points
    P (N, 3); rows the model cannot image: NaN pixels, zero derivatives."""
    if isinstance(model, SplineModel):
        px, Jx, index, w = model.project_jacobian(P)
        n = len(P)
        Jm = np.zeros((n, 2, model.coeffs.size))
        rows = np.arange(n)[:, None]
        Jm[rows, 0, 2 * index] = w
        Jm[rows, 1, 2 * index + 1] = w
        return px, Jm, Jx
    px = model.project(P)
    Jm = projection_jacobian(model, P)
    h = 1e-6 * np.maximum(np.linalg.norm(P, axis=1), 1e-9)[:, None]
    Jx = np.stack([(model.project(P + h * e) - model.project(P - h * e)) / (2 * h)
                   for e in np.eye(3)], axis=-1)
    bad = ~(np.isfinite(px).all(axis=1) & np.isfinite(Jm).all(axis=(1, 2))
            & np.isfinite(Jx).all(axis=(1, 2)))
    px[bad], Jm[bad], Jx[bad] = np.nan, 0.0, 0.0
    return px, Jm, Jx


def n_model_params(model) -> int:
    return model.coeffs.size if isinstance(model, SplineModel) else len(model.params())


def _pose_columns(J: np.ndarray, Jpose: np.ndarray, image_index: np.ndarray, p: int) -> None:
    """Write Jpose (n, 2, 6) into J (n, 2, p + 6K) at each row's image's pose columns."""
    cols = p + 6 * image_index[:, None] + np.arange(6)               # (n, 6)
    J[np.arange(len(J))[:, None, None], np.arange(2)[None, :, None], cols[:, None, :]] = Jpose


def observation_jacobian(model, obs, R: np.ndarray, t: np.ndarray, rows=slice(None)):
    """(J (2n, p + 6K), weighted residuals (2n,) px) of observations ``obs.pixels[rows]``
    (:class:`core.calib.parametric.Observations`) at poses R (K, 3, 3), t (K, 3) (board →
    camera); the rows of observations the model cannot image are zero."""
    p, K = n_model_params(model), len(R)
    k = obs.image_index[rows]
    w = (np.ones(len(obs.pixels)) if obs.weights is None else np.asarray(obs.weights, float))[rows]
    RX = np.einsum("nij,nj->ni", R[k], obs.points[rows])
    px, Jm, Jx = model_jacobians(model, RX + t[k])
    J = np.zeros((len(k), 2, p + 6 * K))
    J[:, :, :p] = Jm
    dP = np.concatenate([-skew(RX), np.broadcast_to(np.eye(3), (len(k), 3, 3))], axis=2)
    _pose_columns(J, Jx @ dP, k, p)
    r = (px - obs.pixels[rows]) * w[:, None]
    ok = np.isfinite(r).all(axis=1)
    J[~ok], r[~ok] = 0.0, 0.0
    return (J * w[:, None, None]).reshape(-1, p + 6 * K), r.ravel()


def normal_matrix(model, obs, R: np.ndarray, t: np.ndarray):
    """(B = J_oᵀJ_o (p + 6K, p + 6K), weighted RSS px², residual entries used), the
    observations taken CHUNK at a time."""
    n = n_model_params(model) + 6 * len(R)
    B, rss, used = np.zeros((n, n)), 0.0, 0
    for a in range(0, len(obs.pixels), CHUNK):
        J, r = observation_jacobian(model, obs, R, t, slice(a, a + CHUNK))
        B += J.T @ J
        rss += float(r @ r)
        used += int(np.count_nonzero(np.any(J != 0, axis=1)))
    return B, rss, used


def _pinv(A: np.ndarray) -> np.ndarray:
    """Pseudo-inverse of a symmetric positive semi-definite A, on its diagonally scaled
    form (near-null directions, relative PINV_RTOL, dropped)."""
    s = np.sqrt(np.clip(np.diag(A), 1e-300, None))
    w, V = np.linalg.eigh(A / np.outer(s, s))
    keep = w > PINV_RTOL * w[-1]
    return ((V[:, keep] / w[keep]) @ V[:, keep].T) / np.outer(s, s)


def bundle_covariance(model, obs, R: np.ndarray, t: np.ndarray) -> BundleCovariance:
    """Covariance σ²(J_oᵀJ_o)⁺ of a parametric model's bundle at its optimum."""
    B, rss, m = normal_matrix(model, obs, R, t)
    p = n_model_params(model)
    sigma2 = rss / max(m - p - 6 * len(R), 1.0)
    return BundleCovariance(sigma2 * _pinv(B), p, float(np.sqrt(sigma2)), float(p + 6 * len(R)))


def start_response(base, obs) -> np.ndarray:
    """(p_b, 2N) d θ_b / d (weighted observations) of the parametric start ``base``: its
    bundle (θ_b and poses, refitted with θ_b fixed at the optimum) linearised."""
    R, t = poses_for(base, obs)
    fit = bundle_reprojection(base, obs, R, t, fix_model=True)
    J1, _ = observation_jacobian(base, obs, fit.R, fit.t)
    return (_pinv(J1.T @ J1) @ J1.T)[:len(base.params())]


def spline_covariance(model, obs, R: np.ndarray, t: np.ndarray, smoothness: float,
                      with_start: bool = True) -> BundleCovariance:
    """Covariance of a SplineModel's bundle (module docstring), unknowns [control points,
    poses, and with ``with_start`` the parametric base's θ_b]: the base was fitted to the
    same observations first (:mod:`core.calib.spline`), the spline's penalty pulls the
    correction to zero, so where no observation reaches the model is its base and its
    uncertainty the base's. δx = A⁻¹J_oᵀ(n − J_b δθ_b), δθ_b = M n (:func:`start_response`),
    J_b = ∂(observations)/∂θ_b; Σ = σ² G Gᵀ of that linear response G to the noise n."""
    J, r = observation_jacobian(model, obs, R, t)
    p = model.coeffs.size
    reg = regulariser(*model.knots, smoothness).toarray()
    A = J.T @ J
    A[:p, :p] += reg.T @ reg
    Ainv = _pinv(A)
    G = Ainv @ J.T                                                   # (p + 6K, 2N)
    if with_start:
        Jb, _ = observation_jacobian(model.base, obs, R, t)
        M = start_response(model.base, obs)
        G = np.vstack([G - (G @ Jb[:, :M.shape[0]]) @ M, M])
    used = int(np.count_nonzero(np.any(J != 0, axis=1)))
    p_eff = float(np.trace(Ainv @ (J.T @ J)))
    sigma2 = float(r @ r) / max(used - p_eff, 1.0)
    return BundleCovariance(sigma2 * G @ G.T, p, float(np.sqrt(sigma2)), p_eff,
                            M.shape[0] if with_start else 0)


def frames_jacobian(model, X: np.ndarray, R: np.ndarray, t: np.ndarray, p: int,
                    n_base: int = 0):
    """(pixels (N, 2), J_q (N, 2, p + 6K + n_base)) of camera-frame points X (N, 3) fixed
    to the boards at poses R, t (module docstring); n_base: with a spline's base θ_b."""
    K = len(R)
    px, Jm, Jx = model_jacobians(model, X)
    Jq = np.zeros((len(X), 2, p + 6 * K + n_base))
    Jq[:, :, :p] = Jm
    if n_base:
        Jq[:, :, p + 6 * K:] = np.nan_to_num(projection_jacobian(model.base, X))
    for k in range(K):
        Jq[:, :, p + 6 * k:p + 6 * k + 3] = Jx @ -skew(X - t[k]) / K
        Jq[:, :, p + 6 * k + 3:p + 6 * k + 6] = Jx / K
    return px, Jq


def frames_covariance(model, cov: BundleCovariance, R: np.ndarray, t: np.ndarray,
                      X: np.ndarray) -> np.ndarray:
    """(N, 2, 2) covariance px² of the projections of camera-frame points X (N, 3) fixed
    to the boards at poses R, t (module docstring); NaN where the model cannot image them."""
    S = np.full((len(X), 2, 2), np.nan)
    for a in range(0, len(X), 512):
        idx = np.flatnonzero(np.isfinite(X[a:a + 512]).all(axis=1)) + a
        if not len(idx):
            continue
        q, Jq = frames_jacobian(model, X[idx], R, t, cov.n_model, cov.n_base)
        ok = np.isfinite(q).all(axis=1)
        S[idx[ok]] = np.einsum("nip,njp->nij", Jq[ok] @ cov.matrix, Jq[ok])
    return S


def frames_uncertainty(model, cov: BundleCovariance, R: np.ndarray, t: np.ndarray,
                       step: int = 32, distance: float = 1.0) -> UncertaintyMap:
    """Projection uncertainty over the image (samples every ``step`` px) of the point at
    ``distance`` (target units) along each pixel's ray, fixed to the boards."""
    w, h = model.image_size
    u = np.arange(step / 2, w, step, dtype=float)
    v = np.arange(step / 2, h, step, dtype=float)
    uu, vv = np.meshgrid(u, v)
    o, d = model.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
    S = frames_covariance(model, cov, R, t, o + distance * d)
    ok = np.isfinite(S).all(axis=(1, 2))
    std, worst = np.full(len(S), np.nan), np.full(len(S), np.nan)
    std[ok] = np.sqrt(np.clip(np.trace(S[ok], axis1=1, axis2=2), 0, None))
    worst[ok] = np.sqrt(np.clip(np.linalg.eigvalsh(S[ok])[:, -1], 0, None))
    return UncertaintyMap(u, v, std.reshape(uu.shape), worst.reshape(uu.shape), distance)
