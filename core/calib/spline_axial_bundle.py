"""Bundle adjustment of the smooth line models (:mod:`core.models.spline_lines`).

Unknowns: the direction corrections D ((R,) ny, nx, 3), the origin field O ((R,) ny,
nx, 3) or, axial, s ((R,) ny, nx, 1) (R regions: one grid each, penalised alike) and the axis a (2 tangent angles α: a = normalize(a₀ + E α)),
and one pose (rotation vector, translation) per image; the base stays fixed. The
observed pixels are fixed, so each observation's 16 B-spline weights are constant.

Residual of observation i (pixel p, target point X, pose k), px: with the ray's frame
F (rows t1, t2, n) and A = (d tangent coordinates of the point about the ray / dp)⁻¹
(2×2: the rays turn and move with p) taken from the model and poses at the start of the
round (a linearisation of the reprojection error about p),

    r = w · A (π(F (R_k X + t_k − o(p))) − π(F g(p))),   π(v) = (v_x, v_y) / v_z,

zero exactly when X lies on the ray of p, and to first order the reprojection error.
The solve is repeated ``ROUNDS`` times, each from a model re-linearised at the last
solution. Penalties (px, as :mod:`core.calib.spline_bundle`'s): ``f · reg(D)`` and
``f / L · reg(O)``, reg = √smoothness · (n_x − 3) · second differences and
(√smoothness + ridge) · the values themselves (a pull to the central start, as the
central spline's; from a linear start, whose fields carry the camera's departure from
any central base — a pushbroom's origins span its track —, the ridge alone), f the median √|det A| (px per radian) and
L the median depth of the points along their rays (target units): an origin offset δ
weighs as the pixel shift f δ / L it causes, so the problem, and its solution in px, is
the same whatever the length unit. The ridge fixes the gauge (origins slide along their
rays, a constant origin offset trades with the poses' translations): the solution has
the origins nearest the frame's origin.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.optimize import least_squares

from core.calib.errors import CalibrationError
from core.calib.spline_bundle import RIDGE, SMOOTHNESS, left_jacobian, second_differences
from core.geometry import pose_vectors, poses_from_vectors, skew
from core.jobs import Cancelled, is_cancelled
from core.models.base import normalize
from core.models.spline_lines import tangent_frames

ROUNDS = 2
#: Jacobians up to this many entries are solved by dense SVD steps (beyond, LSMR is faster)
DENSE_ENTRIES = 5e5
INVISIBLE = 1e3      # px: the residual of an observation behind its ray or off the image


def grid_regulariser(nx: int, ny: int, components: int, smoothness: float,
                     pull: bool = True, regions: int = 1) -> sparse.csr_matrix:
    """Penalty rows on a flattened ((regions,) ny, nx, components) grid (module
    docstring; each region's grid on its own); without ``pull`` the values' rows carry
    the ridge alone."""
    curv = np.sqrt(smoothness) * (nx - 3) * second_differences(nx, ny)
    grid = sparse.vstack([curv, (np.sqrt(smoothness) * pull + RIDGE) * sparse.eye(nx * ny)])
    return sparse.kron(sparse.kron(sparse.eye(regions), grid), sparse.eye(components)).tocsr()


def _pi_jacobian(v: np.ndarray) -> np.ndarray:
    """(N, 2, 3) d π(v) / dv."""
    z = v[:, 2]
    J = np.zeros((len(v), 2, 3))
    J[:, 0, 0] = J[:, 1, 1] = 1.0 / z
    J[:, :, 2] = -v[:, :2] / (z * z)[:, None]
    return J


class LinesProblem:
    """Residuals and sparse Jacobian over x = [D, O (or s, α), poses (K·6)] of one round.

    model: the SplineAxialModel / SplineNoncentralModel to linearise about; obs:
    Observations; R (K, 3, 3), t (K, 3): poses used for the depth scale L; pull: the
    values' pull to zero (module docstring).
    """

    def __init__(self, model, obs, R, t, smoothness: float = SMOOTHNESS, cancel=None,
                 pull: bool = True):
        self.model, self.obs, self.cancel = model, obs, cancel
        p = obs.pixels
        self.index, self.wt, _, _ = model.patch(p)
        self.b = model.base_directions(p)
        g, o, _, Jg, Jo = model.fields(p, jacobian=True)
        k = obs.image_index
        e = np.einsum("nij,nj->ni", R[k], obs.points) + t[k] - o
        F = tangent_frames(g)
        depth = np.einsum("nc,nc->n", F[:, 2], e)
        # d (tangent coordinates of the point about its ray) / dp: the rays turn (Jg) and
        # move (Jo, seen at the point's depth)
        M = np.einsum("nkc,ncd->nkd", F[:, :2], Jg / np.linalg.norm(g, axis=1)[:, None, None]
                      + Jo / depth[:, None, None])
        # observations without a ray, in front of no ray or with a singular M stay at the
        # constant INVISIBLE residual, with zero derivatives
        self.lost = ~(np.isfinite(M).all(axis=(1, 2)) & (depth > 0))
        self.lost[~self.lost] = np.abs(np.linalg.det(M[~self.lost])) < 1e-12
        if (~self.lost).sum() < 6:
            raise CalibrationError("too few observations lie in front of the start model's rays")
        M[self.lost] = np.eye(2)
        g[self.lost] = (0.0, 0.0, 1.0)
        self.b[self.lost] = 0.0
        self.F = tangent_frames(g)
        self.A = np.linalg.inv(M)
        self.f = float(np.median(np.sqrt(np.abs(np.linalg.det(self.A[~self.lost])))))
        self.L = float(np.median(depth[~self.lost]))
        self.axial = model.kind == "axial"
        nx, ny = model.knots
        self.nd, self.no = model.dcoeffs.size, model.ocoeffs.size
        self.na = 2 if self.axial else 0
        self.n_model = self.nd + self.no + self.na
        self.a0 = np.asarray(model.axis) if self.axial else None
        self.E = tangent_frames(self.a0[None])[0, :2].T if self.axial else None       # (3, 2)
        nr = len(model.rects)
        reg_d = self.f * grid_regulariser(nx, ny, 3, smoothness, pull, nr)
        reg_o = self.f / self.L * grid_regulariser(nx, ny, model.n_origin, smoothness, pull, nr)
        self.reg = sparse.block_diag([reg_d, reg_o]).tocsr()
        self.w = (np.ones(len(p)) if obs.weights is None else np.asarray(obs.weights, float))

    def x0(self, R, t) -> np.ndarray:
        return np.concatenate([self.model.dcoeffs.ravel(), self.model.ocoeffs.ravel(),
                               np.zeros(self.na), pose_vectors(R, t).ravel()])

    def _axis(self, alpha):
        v = self.a0 + self.E @ alpha
        n = np.linalg.norm(v)
        a = v / n
        return a, (np.eye(3) - np.outer(a, a)) @ self.E / n

    def unpack(self, x):
        D, O = x[:self.nd], x[self.nd:self.nd + self.no]
        axis = tuple(self._axis(x[self.nd + self.no:self.n_model])[0]) if self.axial else None
        Rk, tk = poses_from_vectors(x[self.n_model:])
        return self.model.with_coeffs(D, O, axis), Rk, tk

    def _state(self, x):
        """Per observation: RX, e, eF, gF, σ (axial origin coordinate) and the axis."""
        D = x[:self.nd].reshape(-1, 3)[self.index]
        Oc = x[self.nd:self.nd + self.no].reshape(-1, self.model.n_origin)[self.index]
        g = self.b + np.einsum("nk,nkc->nc", self.wt, D)
        o = np.einsum("nk,nkc->nc", self.wt, Oc)
        a = da = None
        if self.axial:
            a, da = self._axis(x[self.nd + self.no:self.n_model])
            o = o * a
        Rk, tk = poses_from_vectors(x[self.n_model:])
        k = self.obs.image_index
        RX = np.einsum("nij,nj->ni", Rk[k], self.obs.points)
        e = RX + tk[k] - o
        eF = np.einsum("nij,nj->ni", self.F, e)
        gF = np.einsum("nij,nj->ni", self.F, g)
        return RX, eF, gF, a, da

    def _data(self, eF, gF):
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.einsum("nij,nj->ni", self.A, eF[:, :2] / eF[:, 2:] - gF[:, :2] / gF[:, 2:])
        r[~np.isfinite(r).all(axis=1) | ~(eF[:, 2] > 0) | self.lost] = INVISIBLE
        return r * self.w[:, None]

    def residual(self, x) -> np.ndarray:
        if is_cancelled(self.cancel):
            raise Cancelled("cancelled")
        _, eF, gF, _, _ = self._state(x)
        return np.concatenate([self._data(eF, gF).ravel(), self.reg @ x[:self.nd + self.no]])

    def jacobian(self, x) -> sparse.csr_matrix:
        RX, eF, gF, a, da = self._state(x)
        n, k, w = len(RX), self.obs.image_index, self.w[:, None, None]
        Ge = self.A @ _pi_jacobian(eF) @ self.F * w                             # (n, 2, 3)
        Gg = -(self.A @ _pi_jacobian(gF) @ self.F) * w
        rows = np.arange(2 * n).reshape(n, 2)
        R16 = np.broadcast_to(rows[:, :, None, None], (n, 2, 16, 3))
        blocks = [(R16, 3 * self.index[:, None, :, None] + np.arange(3),
                   Gg[:, :, None, :] * self.wt[:, None, :, None])]
        if self.axial:
            Ga = Ge @ a                                                           # (n, 2)
            blocks.append((np.broadcast_to(rows[:, :, None], (n, 2, 16)),
                           self.nd + np.broadcast_to(self.index[:, None, :], (n, 2, 16)),
                           -Ga[:, :, None] * self.wt[:, None, :]))
            sig = np.einsum("nk,nk->n", self.wt,
                            x[self.nd:self.nd + self.no][self.index])
            blocks.append((np.broadcast_to(rows[:, :, None], (n, 2, 2)),
                           np.broadcast_to(self.nd + self.no + np.arange(2), (n, 2, 2)),
                           -sig[:, None, None] * (Ge @ da)))
        else:
            blocks.append((R16, self.nd + 3 * self.index[:, None, :, None] + np.arange(3),
                           -Ge[:, :, None, :] * self.wt[:, None, :, None]))
        Jl = left_jacobian(x[self.n_model:].reshape(-1, 6)[:, :3])
        dP = np.concatenate([-skew(RX) @ Jl[k], np.broadcast_to(np.eye(3), (n, 3, 3))], axis=2)
        blocks.append((np.broadcast_to(rows[:, :, None], (n, 2, 6)),
                       np.broadcast_to((self.n_model + 6 * k)[:, None, None] + np.arange(6), (n, 2, 6)),
                       Ge @ dP))
        blocks = [np.broadcast_arrays(*b) for b in blocks]
        r, c, v = (np.concatenate([np.ravel(b[i]) for b in blocks]) for i in range(3))
        bad = np.repeat(~(eF[:, 2] > 0) | self.lost, 2)
        v = np.where(bad[r] | ~np.isfinite(v), 0.0, v)
        data = sparse.csr_matrix((v, (r, c)), shape=(2 * n, x.size))
        reg = sparse.hstack([self.reg, sparse.csr_matrix((self.reg.shape[0], x.size - self.nd - self.no))])
        return sparse.vstack([data, reg]).tocsr()


def bundle_lines(model, obs, R, t, *, smoothness: float = SMOOTHNESS, max_nfev: int = 100,
                 rounds: int = ROUNDS, cancel=None, pull: bool = True):
    """Refine a line model's fields (and axis) and the poses R (K, 3, 3), t (K, 3)
    (module docstring; ``pull``: the values pulled to zero). Returns (model, R, t,
    scipy result of the last round)."""
    sol = None
    for _ in range(rounds):
        prob = LinesProblem(model, obs, R, t, smoothness, cancel, pull)
        x0 = prob.x0(R, t)
        n_rows = 2 * len(obs.pixels) + prob.reg.shape[0]
        dense = n_rows * x0.size <= DENSE_ENTRIES
        jac = (lambda x, p=prob: p.jacobian(x).toarray()) if dense else prob.jacobian
        sol = least_squares(prob.residual, x0, jac=jac, method="trf", x_scale="jac",
                            tr_solver="exact" if dense else "lsmr", max_nfev=max_nfev,
                            ftol=1e-10, xtol=1e-10, gtol=1e-10)
        model, R, t = prob.unpack(sol.x)
    return model, R, t, sol


def sample_rays(model, size, obs_pixels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pixels (M, 2), origins, unit directions (M, 3)) of a 33 × 25 grid over the image
    and of the observed pixels, where the model has rays."""
    w, h = size
    gu, gv = np.meshgrid(np.linspace(0, w - 1, 33), np.linspace(0, h - 1, 25))
    px = np.concatenate([np.column_stack([gu.ravel(), gv.ravel()]), obs_pixels])
    o, d = model.unproject(px)
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    return px[ok], o[ok], normalize(d[ok])
