"""Reprojection bundle adjustment of a :class:`core.models.SplineModel`.

Unknowns: the spline's control points (ny, nx, 2) px, its radial profile's (nr,) px
(when it has one) and one pose (rotation vector, translation) per image; the parametric
base, ξ, the domain and the radial range stay fixed. Residuals (:func:`levenberg_marquardt`
on the normal equations of the sparse analytic Jacobian: each observation touches its
4×4 control points, 4 of the profile and its own pose):

* w (project(R_k X + t_k) − q) per observation, px (w: ``obs.weights``);
* ``√smoothness · (n_x − 3) · D²(C − C₀)``: second differences of the control points'
  departure from the start C₀ along x and y, px (the curvature integral in units of the
  domain, so the penalty does not depend on the knot count);
* ``(√smoothness + ridge) · (C − C₀)``, px: the departure itself. C₀ = 0 for a fresh
  spline, so a stiff spline is its base (the parametric fit) and areas no data reaches
  return to it: penalising the curvature alone would leave the correction's affine part
  free, and that part, traded against the poses, predicted held-out images worse than
  the base on real fisheye sets. The tiny ``ridge`` alone (smoothness 0) fixes the exact
  gauge (a rotation about the optical axis absorbed by the spline's linear part);
* the same two terms on the radial profile (second differences along ρ, times nr − 3).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import sparse
from scipy.linalg import cho_factor, cho_solve
from scipy.optimize import OptimizeResult
from scipy.sparse.linalg import spsolve

from core.calib.pose import INVISIBLE_PX, left_jacobian
from core.geometry import pose_vectors, poses_from_vectors, skew
from core.jobs import Cancelled, is_cancelled
from core.models.spline import base_coordinates

SMOOTHNESS = 0.1
RIDGE = 1e-3
#: normal equations up to this many unknowns are solved densely (Cholesky)
DENSE_PARAMS = 3000


def second_differences(nx: int, ny: int) -> sparse.csr_matrix:
    """(m, nx·ny) second differences along x and y of a (ny, nx) grid, flattened C-order."""
    def d2(n):
        return sparse.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n - 2, n))
    return sparse.vstack([sparse.kron(sparse.eye(ny), d2(nx)),
                          sparse.kron(d2(ny), sparse.eye(nx))]).tocsr()


@lru_cache(maxsize=64)
def regulariser(nx: int, ny: int, smoothness: float = SMOOTHNESS,
                nr: int = 0) -> sparse.csr_matrix:
    """Rows acting on the flattened (ny, nx, 2) control points followed by the (nr,)
    radial ones (module docstring); kept per size and smoothness (read only)."""
    curv = np.sqrt(smoothness) * (nx - 3) * second_differences(nx, ny)
    grid = sparse.vstack([curv, (np.sqrt(smoothness) + RIDGE) * sparse.eye(nx * ny)])
    grid = sparse.kron(grid, sparse.eye(2))
    if not nr:
        return grid.tocsr()
    d2 = sparse.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(nr - 2, nr))
    rad = sparse.vstack([np.sqrt(smoothness) * (nr - 3) * d2,
                         (np.sqrt(smoothness) + RIDGE) * sparse.eye(nr)])
    return sparse.block_diag([grid, rad]).tocsr()


class SplineProblem:
    """Residuals and Jacobian of the bundle adjustment over x = [coeffs.ravel(), poses (K·6)].

    model: the start SplineModel (its coeffs are C₀); obs: Observations; smoothness:
    the curvature weight (module docstring).
    """

    def __init__(self, model, obs, smoothness: float = SMOOTHNESS, cancel=None):
        self.model, self.obs, self.cancel = model, obs, cancel
        self.ng = model.coeffs.size
        self.c0 = np.concatenate([model.coeffs.ravel(), model.radial])
        self.nc = self.c0.size
        self.reg = regulariser(*model.knots, smoothness, nr=model.radial.size)
        self.w = (np.ones(len(obs.pixels)) if obs.weights is None
                  else np.asarray(obs.weights, float))

    def spline(self, x):
        """The SplineModel of unknowns x."""
        return self.model.with_coeffs(x[:self.ng], x[self.ng:self.nc])

    def unpack(self, x):
        Rk, tk = poses_from_vectors(x[self.nc:])
        return self.spline(x), Rk, tk

    def _points(self, x):
        Rk, tk = poses_from_vectors(x[self.nc:])
        k = self.obs.image_index
        RX = np.einsum("nij,nj->ni", Rk[k], self.obs.points)
        return RX, RX + tk[k]

    def residual(self, x) -> np.ndarray:
        if is_cancelled(self.cancel):
            raise Cancelled("cancelled")
        m = self.spline(x)
        r = m.project(self._points(x)[1]) - self.obs.pixels
        r[~np.isfinite(r)] = INVISIBLE_PX
        return np.concatenate([(r * self.w[:, None]).ravel(), self.reg @ (x[:self.nc] - self.c0)])

    def jacobian(self, x) -> sparse.csr_matrix:
        m = self.spline(x)
        RX, P = self._points(x)
        _, Jp, index, wts = m.project_jacobian(P)
        n, k = len(P), self.obs.image_index
        rr, rc, rv = self._radial_entries(m, P, wts)
        Jl = left_jacobian(x[self.nc:].reshape(-1, 6)[:, :3])
        dP = np.concatenate([-skew(RX) @ Jl[k], np.broadcast_to(np.eye(3), (n, 3, 3))], axis=2)
        Jpose = (Jp @ dP) * self.w[:, None, None]                          # (n, 2, 6)
        rows = np.arange(2 * n).reshape(n, 2)
        cr = np.repeat(rows[:, :, None], 16, axis=2)                        # (n, 2, 16)
        cc = 2 * index[:, None, :] + np.arange(2)[None, :, None]
        cv = np.repeat((wts * self.w[:, None])[:, None, :], 2, axis=1)
        pr = np.repeat(rows[:, :, None], 6, axis=2)
        pc = np.broadcast_to((self.nc + 6 * k)[:, None, None] + np.arange(6), (n, 2, 6))
        data = sparse.csr_matrix(
            (np.concatenate([cv.ravel(), Jpose.ravel(), rv]),
             (np.concatenate([cr.ravel(), pr.ravel(), rr]),
              np.concatenate([cc.ravel(), pc.ravel(), rc]))),
            shape=(2 * n, x.size))
        reg = sparse.hstack([self.reg, sparse.csr_matrix((self.reg.shape[0], x.size - self.nc))])
        return sparse.vstack([data, reg]).tocsr()


    def _radial_entries(self, m, P, wts):
        """(rows, columns, values) of d residual / d radial control points (empty
        without a profile); rows the model cannot image (weights 0) get none."""
        if not m.radial.size:
            return np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0)
        q = base_coordinates(P, m.xi)
        _, _, index, B = m.radial_correction(np.nan_to_num(q), jacobian=True)
        B = B * (self.w * (wts.sum(axis=1) > 0))[:, None, None]      # (n, 2, 4)
        n = len(P)
        rows = np.broadcast_to(np.arange(2 * n).reshape(n, 2)[:, :, None], B.shape)
        cols = np.broadcast_to(self.ng + index[:, None, :], B.shape)
        return rows.ravel(), cols.ravel(), B.ravel()


def bundle_spline(model, obs, R, t, *, smoothness: float = SMOOTHNESS, max_nfev: int = 100,
                  cancel=None):
    """Refine the control points and poses (module docstring) from the start ``model``
    (C₀) and poses R (K, 3, 3), t (K, 3) by :func:`levenberg_marquardt` on the sparse
    analytic Jacobian. Returns (model, R, t, result: x, cost, fun, nfev, njev, message)."""
    prob = SplineProblem(model, obs, smoothness, cancel)
    x0 = np.concatenate([prob.c0, pose_vectors(R, t).ravel()])
    sol = levenberg_marquardt(prob.residual, prob.jacobian, x0, max_nfev=max_nfev)
    m, Rk, tk = prob.unpack(sol.x)
    return m, Rk, tk, sol


def _damped_solve(A, g: np.ndarray, lam: float) -> np.ndarray:
    """δ of (A + λ diag A) δ = −g, A = JᵀJ (n, n) sparse: dense Cholesky up to
    ``DENSE_PARAMS`` unknowns, else a sparse LU; a least-squares solve when singular."""
    d = A.diagonal()
    D = lam * d + 1e-12 * (d.max() + 1e-300)
    if A.shape[0] <= DENSE_PARAMS:
        M = A.toarray()
        M[np.diag_indices_from(M)] += D
        try:
            return cho_solve(cho_factor(M, check_finite=False), -g, check_finite=False)
        except np.linalg.LinAlgError:
            return np.linalg.lstsq(M, -g, rcond=None)[0]
    return spsolve((A + sparse.diags(D)).tocsc(), -g)


def levenberg_marquardt(fun, jac, x0: np.ndarray, *, max_nfev: int = 100,
                        ftol: float = 1e-10, xtol: float = 1e-10) -> OptimizeResult:
    """Minimise ½‖fun(x)‖² (fun (m,), jac sparse (m, n)) by Levenberg–Marquardt on the
    normal equations JᵀJ (Marquardt's scaling by their diagonal, as scipy's
    ``x_scale="jac"``; Nielsen's damping update). Stops when a step lowers the cost by
    less than ``ftol`` of it, moves x by less than ``xtol`` (relative), or after
    ``max_nfev`` evaluations of fun. Returns x, cost, fun, nfev, njev, message."""
    x, r = x0.astype(float), fun(x0)
    cost = cost2 = 0.5 * float(r @ r)
    nfev, njev, lam, nu = 1, 0, 1e-3, 2.0
    message = "maximum number of evaluations reached"
    while nfev < max_nfev:
        J = jac(x)
        njev += 1
        A, g = (J.T @ J).tocsr(), J.T @ r
        while nfev < max_nfev:
            dx = _damped_solve(A, g, lam)
            x2 = x + dx
            r2 = fun(x2)
            nfev += 1
            cost2 = 0.5 * float(r2 @ r2)
            if cost2 < cost:
                break
            lam, nu = lam * nu, 2 * nu
            if lam > 1e12:
                message = "no further decrease of the cost"
                break
        if not cost2 < cost:           # nfev spent or λ at its cap: x stays
            break
        pred = 0.5 * float(dx @ (lam * (A.diagonal() * dx) - g))
        gain = (cost - cost2) / pred if pred > 0 else 1.0
        lam, nu = max(lam * max(1 / 3, 1 - (2 * gain - 1) ** 3), 1e-15), 2.0
        done = (cost - cost2 <= ftol * cost
                or np.linalg.norm(dx) <= xtol * (xtol + np.linalg.norm(x)))
        x, r, cost = x2, r2, cost2
        if done:
            message = "converged"
            break
    return OptimizeResult(x=x, cost=cost, fun=r, nfev=nfev, njev=njev, message=message)
