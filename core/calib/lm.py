"""Levenberg–Marquardt bundle adjustment of a parametric camera and one pose per image.

Minimises Σ ρ(w² ‖project(R_k X + t_k) − q‖²) over the model parameters θ (P,) and
the poses, with the model's analytic Jacobian (``model.project_jacobian``). The
normal equations have the block-arrow form of bundle adjustment — a dense P × P
block for θ, one 6 × 6 block per image, their couplings — and are solved by the
Schur complement on θ: each iteration costs O(N P²) to build and O(K + P³) to
solve. Poses are updated on the left, ``R ← exp([δ]ₓ) R``, ``t ← t + δt``.

Synopsis::

    fit = levenberg_marquardt(model, pixels, points, image_index, R, t)
    fit.model, fit.R, fit.t, fit.rms_px, fit.schur   # schur: undamped S (P, P)

Units: pixels px, points in target units, rotations in rad.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.calib.errors import CalibrationError
from core.geometry import rodrigues
from core.calib.pose import INVISIBLE_PX
from core.jobs import Cancelled, is_cancelled
from core.models.base import ModelError


@dataclass(frozen=True)
class LMFit:
    """model; R (K, 3, 3), t (K, 3); cost: ½ Σ ρ of the weighted residuals; n_res:
    residual entries (2N); nit: iterations; schur: (P, P) reduced normal matrix
    (poses eliminated) at the optimum, empty when the model was fixed."""

    model: object
    R: np.ndarray
    t: np.ndarray
    cost: float
    n_res: int
    nit: int
    schur: np.ndarray


class _Problem:
    """Residuals and block normal equations of one data set; obs sorted by image."""

    def __init__(self, pixels, points, image_index, weights, loss, f_scale, fix_model):
        self.q, self.X, self.idx = pixels, points, image_index
        self.w = None if weights is None else np.asarray(weights, float)[:, None]
        self.loss, self.f2 = loss, f_scale * f_scale
        self.fix_model = fix_model
        self.K = int(image_index.max()) + 1
        self.starts = np.searchsorted(image_index, np.arange(self.K))
        self.ends = np.append(self.starts[1:], len(image_index))

    def residuals(self, model, R, t, jacobians: bool):
        RX = np.einsum("nij,nj->ni", R[self.idx], self.X)
        if jacobians:
            uv, JX, Jp = model.project_jacobian(RX + t[self.idx])
        else:
            uv, JX, Jp = model.project(RX + t[self.idx]), None, None
        r = uv - self.q
        bad = ~np.isfinite(r).all(axis=1)
        r[bad] = INVISIBLE_PX
        if self.w is not None:
            r = r * self.w
        return r, bad, RX, JX, Jp

    def robust(self, r):
        """(cost, per-observation sqrt weight (N,) or None) of the loss on residuals r."""
        if self.loss == "linear":
            return 0.5 * float(np.sum(r * r)), None
        z = r * r / self.f2                         # soft_l1 per entry, as scipy's
        cost = float(np.sum(self.f2 * (np.sqrt(1 + z) - 1)))
        return cost, (1 + z) ** -0.25

    def normal(self, model, R, t):
        """(cost, U (P,P), W (K,P,6), V (K,6,6), gc (P,), gk (K,6)) at a state; U, W, gc
        are None when the model is fixed."""
        r, bad, RX, JX, Jp = self.residuals(model, R, t, True)
        cost, sw = self.robust(r)
        # ∂/∂δ of (exp([δ]ₓ) R) X at δ = 0 is −[R X]ₓ: row a of JX gives (R X) × a
        blocks = [np.cross(RX[:, None, :], JX), JX]
        if not self.fix_model:
            blocks.insert(0, np.where(np.isfinite(Jp), Jp, 0.0))
        J = np.concatenate(blocks, axis=2)                             # (N, 2, P + 6)
        scale = np.where(bad, 0.0, 1.0)[:, None]
        if self.w is not None:
            scale = scale * self.w
        if sw is not None:
            r, scale = r * sw, scale * sw
        J = (J * scale[:, :, None]).reshape(2 * len(r), -1)
        r = r.ravel()
        n = J.shape[1]
        M = np.empty((self.K, n, n))
        g = np.empty((self.K, n))
        for k, (a, b) in enumerate(zip(2 * self.starts, 2 * self.ends)):
            M[k] = J[a:b].T @ J[a:b]
            g[k] = J[a:b].T @ r[a:b]
        P = n - 6
        V, gk = M[:, P:, P:], g[:, P:]
        if self.fix_model:
            return cost, None, None, V, None, gk
        return cost, M[:, :P, :P].sum(0), M[:, :P, P:], V, g[:, :P].sum(0), gk


def _schur(U, W, V, gc, gk, lam):
    """Damped steps (δθ (P,), δposes (K, 6)), the decrease of the linear model they
    predict, and the undamped Schur complement S (P, P)."""
    Dv = np.einsum("kii->ki", V) + 1e-12
    Vi = np.linalg.inv(V + lam * Dv[:, :, None] * np.eye(6))
    if U is None:
        dk = -np.einsum("kij,kj->ki", Vi, gk)
        return None, dk, 0.5 * float(np.sum(lam * Dv * dk * dk - gk * dk)), None
    WVi = W @ Vi                                                       # (K, P, 6)
    S = U - np.einsum("kpi,kqi->pq", WVi, W)
    Du = np.diag(U) + 1e-12
    dc = np.linalg.solve(S + lam * np.diag(Du), -(gc - np.einsum("kpi,ki->p", WVi, gk)))
    dk = -np.einsum("kij,kj->ki", Vi, gk + np.einsum("kpi,p->ki", W, dc))
    pred = 0.5 * float(np.sum(lam * Dv * dk * dk - gk * dk) + np.sum(lam * Du * dc * dc - gc * dc))
    return dc, dk, pred, S


def _step(model, R, t, dc, dk):
    m = model if dc is None else model.with_params(model.params() + dc)
    return m, rodrigues(dk[:, :3]) @ R, t + dk[:, 3:]


def levenberg_marquardt(model, pixels, points, image_index, R, t, *, weights=None,
                        loss="linear", f_scale=1.0, fix_model=False, max_iter=200,
                        ftol=1e-10, xtol=1e-12, cancel=None) -> LMFit:
    """Refine ``model`` and poses R (K,3,3), t (K,3) on observations pixels (N,2) of
    target points (N,3) in image ``image_index`` (N,) (non-decreasing, every image
    0..K-1 present). loss: "linear" or "soft_l1" (scale ``f_scale`` px). Stops when a
    step lowers the cost by less than ``ftol`` relatively, moves the parameters by less
    than ``xtol`` relatively, or after ``max_iter`` iterations."""
    if np.any(np.diff(image_index) < 0):
        raise CalibrationError("levenberg_marquardt: observations must be grouped by image")
    prob = _Problem(np.asarray(pixels, float), np.asarray(points, float),
                    np.asarray(image_index), weights, loss, f_scale, fix_model)
    cost, *blocks = prob.normal(model, R, t)
    lam, nu, nit = 1e-3, 2.0, 0
    while nit < max_iter:
        if is_cancelled(cancel):
            raise Cancelled("cancelled")
        nit += 1
        dc, dk, pred, _ = _schur(*blocks, lam)
        try:
            m2, R2, t2 = _step(model, R, t, dc, dk)
            cost2 = prob.robust(prob.residuals(m2, R2, t2, False)[0])[0]
        except ModelError:
            cost2 = np.inf
        if not cost2 < cost:
            lam, nu = lam * nu, 2 * nu
            if lam > 1e12:
                break
            continue
        gain = (cost - cost2) / pred if pred > 0 else 1.0          # Nielsen's update
        lam, nu = max(lam * max(1 / 3, 1 - (2 * gain - 1) ** 3), 1e-15), 2.0
        step = np.linalg.norm(dk) if dc is None else np.hypot(np.linalg.norm(dk), np.linalg.norm(dc))
        ref = np.sqrt(np.sum(t2 * t2) + R2.shape[0] + (0 if dc is None else np.sum(m2.params() ** 2)))
        done = cost - cost2 <= ftol * cost or step <= xtol * (xtol + ref)
        model, R, t = m2, R2, t2
        cost, *blocks = prob.normal(model, R, t)
        if done:
            break
    S = np.zeros((0, 0)) if fix_model else _schur(*blocks, 0.0)[3]
    return LMFit(model, R, t, cost, 2 * len(pixels), nit, S)
