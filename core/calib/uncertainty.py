"""Uncertainty and trust: parameter covariance and projection-uncertainty maps.

From a bundle adjustment's Jacobian J at the optimum (observation noise σ estimated
from the residuals, σ² = 2·cost / (n − p)), the covariance of all parameters is
σ²(JᵀJ)⁻¹; its model-parameter block is the marginal covariance of the intrinsics
(poses marginalised). A point fixed in the camera frame then projects with the
covariance Σ_q = J_q Σ_θ J_qᵀ, J_q = ∂project/∂θ — the figure mrcal reports as
projection uncertainty. Near-singular normal equations mean parameters the data
do not determine: they are named in the warnings.

Synopsis::

    cov = schur_covariance(fit.schur, rss, dof)   # poses eliminated
    umap = projection_uncertainty(model, cov.matrix, step=40, distance=1.0)
    umap.std_px   # (H', W') expected pixel displacement RMS, NaN outside the model
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Relative eigenvalue below which a direction of the normal equations is "not determined".
SINGULAR_RTOL = 1e-10


@dataclass(frozen=True)
class Covariance:
    """matrix: (p, p) marginal covariance of the model parameters; sigma: noise (px);
    rel_eig_min: smallest eigenvalue of the scaled normal equations relative to the
    largest; poorly: indices of parameters with (near-)undetermined values."""

    matrix: np.ndarray
    sigma: float
    rel_eig_min: float
    poorly: tuple[int, ...]

    def std(self) -> np.ndarray:
        return np.sqrt(np.clip(np.diag(self.matrix), 0, None))

    def warnings(self, names) -> list[str]:
        if not self.poorly:
            return []
        bad = ", ".join(names[i] for i in self.poorly)
        return [f"parameters not determined by the data (near-singular normal equations): {bad}"]


def schur_covariance(S: np.ndarray, rss: float, dof: int) -> Covariance:
    """Covariance of the model parameters from the reduced normal matrix S (P, P) of a
    bundle adjustment (poses eliminated by the Schur complement, so σ²S⁻¹ is their
    marginal covariance); rss: Σ of the squared residual entries (px²), dof: entries
    minus parameters (poses included)."""
    return _covariance(S, rss / max(dof, 1))


def _covariance(JtJ: np.ndarray, sigma2: float) -> Covariance:
    """σ² (JᵀJ)⁺ on the diagonally scaled matrix; near-singular directions dropped and
    the parameters they load on named."""
    scale = np.sqrt(np.clip(np.diag(JtJ), 1e-300, None))
    A = JtJ / np.outer(scale, scale)
    w, V = np.linalg.eigh(A)
    rel = float(w[0] / w[-1]) if w[-1] > 0 else 0.0
    keep = w > SINGULAR_RTOL * w[-1]
    Ainv = (V[:, keep] / w[keep]) @ V[:, keep].T
    cov = sigma2 * Ainv / np.outer(scale, scale)
    # a parameter is undetermined when a dropped direction loads on it
    poorly = tuple(i for i in range(len(A))
                   if (~keep).any() and np.max(np.abs(V[i, ~keep])) > 0.1)
    return Covariance(cov, float(np.sqrt(sigma2)), rel, poorly)


@dataclass(frozen=True)
class UncertaintyMap:
    """u (W',), v (H',) sample pixel coordinates; std_px (H', W') RMS displacement
    √trace(Σ_q) of the projection of a camera-frame point seen at that pixel at
    ``distance``; worst_px (H', W') its largest-axis std."""

    u: np.ndarray
    v: np.ndarray
    std_px: np.ndarray
    worst_px: np.ndarray
    distance: float


def projection_jacobian(model, points: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """(N, 2, p) ∂project(points)/∂params by central differences (relative steps)."""
    p0 = model.params()
    base = model.project(points)
    J = np.empty((len(points), 2, len(p0)))
    for i, v in enumerate(p0):
        h = eps * max(abs(v), 1.0)
        dp = np.zeros_like(p0)
        dp[i] = h
        J[:, :, i] = (model.with_params(p0 + dp).project(points)
                      - model.with_params(p0 - dp).project(points)) / (2 * h)
    J[~np.isfinite(base).all(axis=1)] = np.nan
    return J


def projection_covariance(model, cov: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N, 2, 2) covariance (px²) of the projections of camera-frame points (N, 3)."""
    J = projection_jacobian(model, points)
    return np.einsum("nip,pq,njq->nij", J, cov, J)


def projection_uncertainty(model, cov: np.ndarray, step: int = 32,
                           distance: float = 1.0) -> UncertaintyMap:
    """Projection uncertainty over the image on a grid of ``step``-px samples."""
    w, h = model.image_size
    u = np.arange(step / 2, w, step, dtype=float)
    v = np.arange(step / 2, h, step, dtype=float)
    uu, vv = np.meshgrid(u, v)
    pix = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = model.unproject(pix)
    X = o + distance * d
    S = projection_covariance(model, cov, X)
    ok = np.isfinite(S).all(axis=(1, 2))
    std = np.full(len(pix), np.nan)
    worst = np.full(len(pix), np.nan)
    std[ok] = np.sqrt(np.trace(S[ok], axis1=1, axis2=2))
    worst[ok] = np.sqrt(np.linalg.eigvalsh(S[ok])[:, -1])
    return UncertaintyMap(u, v, std.reshape(uu.shape), worst.reshape(uu.shape), distance)
