"""Ray–point bundle adjustment of generic cameras (docs/algorithms.md §5.5).

The cost sums, over every observed (ray i, grid j) pair, the squared distance between
the mapped grid point ``X_ij = R_j Q_ij + t_j`` and ray i. The closest point on the ray
is eliminated in closed form, so each observation gives two residuals: the components
of ``X_ij − o_i`` along two unit vectors ``e1_i, e2_i`` orthogonal to the direction
``D_i`` (``(e1, e2, D)`` is the rotation ``U_i`` of the ray). The reference grid is fixed
(the gauge).

Unknowns, all as minimal local updates about the current estimate (re-based after
each solve, so the Jacobian is exact at the optimum):

* central: the centre O (3) and per ray 2 angles, ``U ← U Rx(a) Ry(b)``;
* axial: the axis (2 for its point across the axis, 2 angles for its direction) and
  per ray its position λ on the axis and 2 angles;
* non-central: per ray 2 angles and 2 shifts of its origin across the ray, exactly
  4 parameters per ray (a line has 4 degrees of freedom);
* poses: per non-reference grid an so(3) increment, ``R ← exp([w]×) R``, and t.

Optional per-observation weights (scalars or 2×2 matrices) turn the 3D residual into
an approximate image residual: :func:`core.calib.reprojection.reprojection_weights` derives, from the ray
field's local derivatives, the linear map from the ray–point offset to pixels, so
the weighted problem is the first-order reprojection bundle adjustment (its
residuals are in pixels and a robust loss scale ``f_scale`` is then in pixels).

Synopsis::

    prob = RayProblem.build(kind, ray_index, grid_index, points, n_rays, n_grids, ref)
    sol = bundle_adjust(prob, state, loss="soft_l1", f_scale=1.0)
    sol.state.directions, sol.state.R, sol.residuals  # (n_rays,3), (K,3,3), (M,2)
    J = jacobian(prob, sol.state)                      # scipy.sparse (2M, p)
    cov = covariance(prob, sol.state, sigma=0.5)       # marginal blocks
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from core.errors import RaycalError
from core.geometry import d_rot_x, d_rot_y, frame_of, rot_x, rot_y
from core.jobs import Cancelled, is_cancelled

KIND_RAY_PARAMS = {"central": 2, "axial": 3, "noncentral": 4}
KIND_SHARED_PARAMS = {"central": 3, "axial": 4, "noncentral": 0}
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")


class BundleError(RaycalError):
    """The bundle adjustment cannot run on this data (one-line reason)."""


# --- problem and state ------------------------------------------------------------------
@dataclass(frozen=True)
class RayProblem:
    """Observations of a ray–point bundle adjustment.

    kind: "central" | "axial" | "noncentral";
    ray_index: (M,) int, ray of each observation (0..n_rays-1);
    grid_index: (M,) int, grid of each observation (0..n_grids-1);
    points: (M, 3) target coordinates of the observed grid points (target units);
    n_rays, n_grids: sizes; ref: index of the grid held fixed (gauge);
    weights: None, (M,) scalars or (M, 2, 2) matrices applied to each residual pair.
    """

    kind: str
    ray_index: np.ndarray
    grid_index: np.ndarray
    points: np.ndarray
    n_rays: int
    n_grids: int
    ref: int = 0
    weights: np.ndarray | None = None

    @classmethod
    def build(cls, kind, ray_index, grid_index, points, n_rays, n_grids, ref=0,
              weights=None) -> "RayProblem":
        if kind not in KIND_RAY_PARAMS:
            raise BundleError(f"kind must be central, axial or noncentral, got {kind!r}")
        ri = np.asarray(ray_index, np.int64).reshape(-1)
        gi = np.asarray(grid_index, np.int64).reshape(-1)
        Q = np.asarray(points, float).reshape(-1, 3)
        if not (len(ri) == len(gi) == len(Q)):
            raise BundleError("ray_index, grid_index and points differ in length")
        if len(ri) == 0:
            raise BundleError("no observations to adjust")
        if not np.isfinite(Q).all():
            raise BundleError("observed target points must be finite")
        w = None if weights is None else np.asarray(weights, float)
        return cls(kind, ri, gi, Q, int(n_rays), int(n_grids), int(ref), w)

    @property
    def n_obs(self) -> int:
        return len(self.ray_index)

    def with_weights(self, weights) -> "RayProblem":
        return replace(self, weights=None if weights is None else np.asarray(weights, float))

    def n_params(self) -> int:
        """Free parameters: shared + rays × per-ray + 6 per non-reference grid."""
        return (KIND_SHARED_PARAMS[self.kind] + self.n_rays * KIND_RAY_PARAMS[self.kind]
                + 6 * (self.n_grids - 1))

    def n_residuals(self) -> int:
        return 2 * self.n_obs


@dataclass(frozen=True)
class RayState:
    """Current estimate: rays in the model frame and grid poses.

    origins (n_rays, 3), directions (n_rays, 3) unit; R (K, 3, 3), t (K, 3);
    center (3,) for central, axis_point (3,), axis_dir (3,) unit for axial.
    For central states every origin equals ``center``; for axial ones every origin
    lies on the axis.
    """

    kind: str
    origins: np.ndarray
    directions: np.ndarray
    R: np.ndarray
    t: np.ndarray
    center: np.ndarray | None = None
    axis_point: np.ndarray | None = None
    axis_dir: np.ndarray | None = None

    def mapped_points(self, prob: RayProblem) -> np.ndarray:
        """(M, 3) observed points mapped into the model frame."""
        R = self.R[prob.grid_index]
        return np.einsum("mij,mj->mi", R, prob.points) + self.t[prob.grid_index]


def ray_point_distances(prob: RayProblem, state: RayState) -> np.ndarray:
    """(M,) distance of each mapped observation to its ray (target units)."""
    X = state.mapped_points(prob)
    y = X - state.origins[prob.ray_index]
    d = state.directions[prob.ray_index]
    perp = y - np.einsum("mi,mi->m", y, d)[:, None] * d
    return np.linalg.norm(perp, axis=1)


# --- parameterisation -----------------------------------------------------------------
class _Param:
    """Local parameterisation about a base state (x = 0 reproduces the base)."""

    def __init__(self, prob: RayProblem, base: RayState):
        self.prob, self.base, self.kind = prob, base, prob.kind
        self.k = KIND_RAY_PARAMS[self.kind]
        self.ns = KIND_SHARED_PARAMS[self.kind]
        self.U = frame_of(base.directions)
        self.free = np.array([g for g in range(prob.n_grids) if g != prob.ref], np.int64)
        self.pose_slot = np.full(prob.n_grids, -1, np.int64)
        self.pose_slot[self.free] = np.arange(len(self.free))
        self.o_ray = self.ns
        self.o_pose = self.ns + prob.n_rays * self.k
        self.n = self.o_pose + 6 * len(self.free)
        if self.kind == "axial":
            ad = np.asarray(base.axis_dir, float)
            self.Ua = frame_of(ad[None])[0]
            ap = np.asarray(base.axis_point, float)
            self.lam0 = (base.origins - ap) @ self.Ua[:, 2]
            self.A0 = ap

    def split(self, x):
        shared = x[:self.ns]
        rays = x[self.o_ray:self.o_pose].reshape(self.prob.n_rays, self.k)
        poses = x[self.o_pose:].reshape(len(self.free), 6)
        return shared, rays, poses

    def state(self, x) -> RayState:
        shared, rays, poses = self.split(x)
        b = self.base
        M = self.U @ rot_x(rays[:, 0]) @ rot_y(rays[:, 1])
        D = M[:, :, 2]
        R, t = b.R.copy(), b.t.copy()
        if len(self.free):
            R[self.free] = Rotation.from_rotvec(poses[:, :3]).as_matrix() @ b.R[self.free]
            t[self.free] = b.t[self.free] + poses[:, 3:]
        if self.kind == "central":
            c = b.center + shared
            return RayState("central", np.broadcast_to(c, D.shape).copy(), D, R, t, center=c)
        if self.kind == "noncentral":
            o = b.origins + self.U[:, :, 0] * rays[:, 2:3] + self.U[:, :, 1] * rays[:, 3:4]
            return RayState("noncentral", o, D, R, t)
        A = self.A0 + self.Ua[:, 0] * shared[0] + self.Ua[:, 1] * shared[1]
        Da = self.Ua @ rot_x(shared[2:3])[0] @ rot_y(shared[3:4])[0][:, 2]
        lam = self.lam0 + rays[:, 2]
        o = A + lam[:, None] * Da
        return RayState("axial", o, D, R, t, axis_point=A, axis_dir=Da)

    def _terms(self, x):
        """(state, sin and cos of the rays' angle b (M,) or None at x = 0, mapped points
        less their origins y (M, 3), the rotated grid points R Q (M, 3), the rays' frames
        U Ra Rb (M, 3, 3), w = (U Ra)ᵀ y (M, 3), weighted residuals (M, 2)) at increment
        x, kept for x = 0: a solver re-based at each accepted step evaluates its base twice
        (the cost of the trial, then the Jacobian)."""
        zero = not np.any(x)
        if zero and getattr(self, "_zero", None) is not None:
            return self._zero
        p = self.prob
        _, rays, _ = self.split(x)
        st = self.state(x)
        ri, gi = p.ray_index, p.grid_index
        RQ = np.einsum("mij,mj->mi", st.R[gi], p.points)
        y = RQ + st.t[gi] - st.origins[ri]
        if zero:                                 # Ra = Rb = I
            sb, Mi = None, self.U[ri]
            w = np.einsum("mij,mi->mj", Mi, y)
        else:
            sb = (np.sin(rays[ri, 1]), np.cos(rays[ri, 1]))
            UA = self.U @ rot_x(rays[:, 0])
            Mi = (UA @ rot_y(rays[:, 1]))[ri]                     # (M,3,3)
            w = np.einsum("mij,mi->mj", UA[ri], y)
        r = w[:, :2] if zero else np.einsum("mik,mi->mk", Mi[:, :, :2], y)      # (M,2)
        W = p.weights
        if W is not None:
            r = r * W[:, None] if W.ndim == 1 else np.einsum("mab,mb->ma", W, r)
        out = (st, sb, y, RQ, Mi, w, r)
        if zero:
            self._zero = out
        return out

    def blocks(self, x, scale=None):
        """The Jacobian of the weighted residuals at increment x by observation: (r (M, 2),
        V (M, 2, k + ns + 6)): each observation's two rows on its ray's k parameters, the
        ns shared ones and its grid's pose (zero for the reference grid), times ``scale``
        (M,) when given (r is not scaled)."""
        p = self.prob
        shared, rays, _ = self.split(x)
        st, sc, y, RQ, Mi, w, r = self._terms(x)
        ri, m, k = p.ray_index, p.n_obs, self.k
        B = Mi[:, :, :2].transpose(0, 2, 1)                       # (M,2,3) dr/dy
        V = np.zeros((m, 2, k + self.ns + 6))
        # ray angles a, b: r = (Rb(b)ᵀ Ra(a)ᵀ Uᵀ y)[:2], w = Ra(a)ᵀ Uᵀ y
        if sc is None:
            V[:, 1, 0], V[:, 0, 1] = w[:, 2], -w[:, 2]
        else:
            sb, cb = sc
            V[:, 0, 0], V[:, 1, 0] = sb * w[:, 1], w[:, 2]
            V[:, 0, 1] = -sb * w[:, 0] - cb * w[:, 2]
        if self.kind == "central":
            V[:, :, k:k + 3] = -B
        elif self.kind == "noncentral":
            V[:, :, 2:4] = -np.matmul(B, self.U[ri, :, :2])
        else:
            lam = self.lam0 + rays[:, 2]
            Rsa, Rsb = rot_x(shared[2:3])[0], rot_y(shared[3:4])[0]
            dDa_a = self.Ua @ d_rot_x(shared[2:3])[0] @ Rsb[:, 2]
            dDa_b = self.Ua @ Rsa @ d_rot_y(shared[3:4])[0][:, 2]
            Bf = B.reshape(-1, 3)
            V[:, :, 2] = -(Bf @ st.axis_dir).reshape(m, 2)
            sh = -(Bf @ np.column_stack([self.Ua[:, 0], self.Ua[:, 1], dDa_a, dDa_b])
                   ).reshape(m, 2, 4)
            sh[:, :, 2:] *= lam[ri][:, None, None]
            V[:, :, k:k + 4] = sh
        o = k + self.ns
        q = RQ[:, None, :]
        V[:, :, o] = q[:, :, 1] * B[:, :, 2] - q[:, :, 2] * B[:, :, 1]   # −B [RQ]× = RQ × B
        V[:, :, o + 1] = q[:, :, 2] * B[:, :, 0] - q[:, :, 0] * B[:, :, 2]
        V[:, :, o + 2] = q[:, :, 0] * B[:, :, 1] - q[:, :, 1] * B[:, :, 0]
        V[:, :, o + 3:] = B
        free = self.pose_slot[p.grid_index] >= 0
        if not free.all():
            V[~free, :, o:] = 0.0
        W = p.weights
        if W is not None and W.ndim == 1:
            W = W if scale is None else W * scale
            return r, V * W[:, None, None]
        if W is not None:
            return r, np.matmul(W if scale is None else W * scale[:, None, None], V)
        return r, V if scale is None else V * scale[:, None, None]

    def columns(self) -> np.ndarray:
        """(M, k + ns + 6) parameter index of each column of :meth:`blocks`, −1 for the
        reference grid's pose."""
        p = self.prob
        slot = self.pose_slot[p.grid_index][:, None]
        return np.concatenate([
            self.o_ray + p.ray_index[:, None] * self.k + np.arange(self.k),
            np.broadcast_to(np.arange(self.ns), (p.n_obs, self.ns)),
            np.where(slot >= 0, self.o_pose + 6 * slot + np.arange(6), -1)], axis=1)

    def residuals_and_jac(self, x, want_jac: bool, scale=None):
        """(M, 2) weighted residuals at increment x and, with want_jac, the sparse
        Jacobian (2M, n), each observation's two rows times ``scale`` (M,) when given."""
        if not want_jac:
            return self._terms(x)[-1], None
        r, V = self.blocks(x, scale)
        m = self.prob.n_obs
        C_ = np.broadcast_to(self.columns()[:, None, :], V.shape)
        R_ = np.broadcast_to(np.arange(2 * m).reshape(m, 2)[:, :, None], V.shape)
        keep = C_ >= 0
        return r, sp.csr_matrix((V[keep], (R_[keep], C_[keep])), shape=(2 * m, self.n))

    def sparsity(self) -> sp.csr_matrix:
        """Structure of the Jacobian (for ``least_squares(jac_sparsity=...)``)."""
        _, J = self.residuals_and_jac(np.zeros(self.n), True)
        S = J.copy()
        S.data = np.ones_like(S.data)
        return S


# --- solving -----------------------------------------------------------------------------
@dataclass(frozen=True)
class BundleResult:
    """state: refined RayState; residuals: (M, 2) weighted residuals at the optimum
    (pixels when weights are reprojection weights, target units otherwise);
    cost: ½Σr²; nfev: residual evaluations; success, message: from least_squares;
    n_params, n_residuals: problem size."""

    state: RayState
    residuals: np.ndarray
    cost: float
    nfev: int
    success: bool
    message: str
    n_params: int
    n_residuals: int


def check_problem(prob: RayProblem) -> None:
    """Raise BundleError when some ray or grid is not determined by the observations."""
    if prob.n_grids < 1 or not (0 <= prob.ref < prob.n_grids):
        raise BundleError("reference grid index out of range")
    counts = np.bincount(prob.ray_index, minlength=prob.n_rays)
    if prob.kind != "central":
        grids_per_ray = np.zeros(prob.n_rays, np.int64)
        pairs = np.unique(np.column_stack([prob.ray_index, prob.grid_index]), axis=0)
        np.add.at(grids_per_ray, pairs[:, 0], 1)
        if (grids_per_ray < 2).any():
            raise BundleError(f"{int((grids_per_ray < 2).sum())} rays have points from fewer "
                              f"than 2 grids: too few grid points per ray for {prob.kind} "
                              "bundle adjustment")
    elif (counts < 1).any():
        raise BundleError(f"{int((counts < 1).sum())} rays have no observation")
    per_grid = np.bincount(prob.grid_index, minlength=prob.n_grids)
    if (np.delete(per_grid, prob.ref) < 3).any():
        raise BundleError("a grid has fewer than 3 observations on calibrated rays")


def _loss_weights(sq: np.ndarray, loss: str, f_scale: float) -> tuple[np.ndarray, float]:
    """IRLS weights ρ'(z) and cost ½ f² Σ ρ(z) for z = ‖r‖² / f² per observation (M,)."""
    z = sq / f_scale ** 2
    if loss == "linear":
        return np.ones_like(z), 0.5 * float(np.sum(sq))
    if loss == "soft_l1":
        rho, w = 2.0 * (np.sqrt(1.0 + z) - 1.0), 1.0 / np.sqrt(1.0 + z)
    elif loss == "huber":
        big = z > 1.0
        rho = np.where(big, 2.0 * np.sqrt(np.maximum(z, 1.0)) - 1.0, z)
        w = np.where(big, 1.0 / np.sqrt(np.maximum(z, 1.0)), 1.0)
    elif loss == "cauchy":
        rho, w = np.log1p(z), 1.0 / (1.0 + z)
    else:                                                     # arctan
        rho, w = np.arctan(z), 1.0 / (1.0 + z ** 2)
    return w, 0.5 * f_scale ** 2 * float(np.sum(rho))


class _Layout:
    """Where each observation's products go in the normal equations of a problem (the
    same for every linearisation): flat indices into the ray blocks (rr), the ray
    gradient (rk) and the ray × global block (rg; the reference grid's pose columns,
    zero in :meth:`_Param.blocks`, are added to column 0), and the observations grid by
    grid for the global block."""

    def __init__(self, par: "_Param"):
        p, k, ns = par.prob, par.k, par.ns
        m, nr = p.n_obs, p.n_rays
        g = self.g = ns + 6 * len(par.free)
        self.ns = ns
        self.gidx = np.concatenate([np.arange(ns), np.arange(par.o_pose, par.n)]
                                   ).astype(np.int64)
        slot = par.pose_slot[p.grid_index][:, None]
        gcol = np.concatenate([np.broadcast_to(np.arange(ns), (m, ns)),
                               np.where(slot >= 0, ns + 6 * slot + np.arange(6), 0)], axis=1)
        rk = p.ray_index[:, None] * k + np.arange(k)                        # (M, k)
        self.rk = rk.ravel()
        self.rr = ((rk * k)[:, :, None] + np.arange(k)).ravel()
        self.dense = nr * k * g <= 3e7
        if not g:                                # no global parameter
            gcol = gcol[:, :0]
        self.ncols = gcol.shape[1]
        self.rg = ((rk * g)[:, :, None] + gcol[:, None, :]).ravel()
        order = np.argsort(p.grid_index, kind="stable")
        cuts = np.flatnonzero(np.diff(p.grid_index[order])) + 1
        self.grids = []              # (observations (a slice when contiguous), pose column)
        for seg in np.split(order, cuts):
            s = par.pose_slot[p.grid_index[seg[0]]]
            if np.all(np.diff(seg) == 1):
                seg = slice(int(seg[0]), int(seg[-1]) + 1)
            self.grids.append((seg, ns + 6 * s if s >= 0 else -1))

    def global_sums(self, Vg: np.ndarray, r: np.ndarray):
        """(Hgg (g, g), g_g (g,)) from the global columns Vg (M, 2, ns + 6) and residuals
        r (M, 2), summed grid by grid: a grid's observations touch only the shared
        parameters and its own pose (none for the reference grid)."""
        ns = self.ns
        Hgg, g_g = np.zeros((self.g, self.g)), np.zeros(self.g)
        for seg, c in self.grids:
            J = Vg[seg].reshape(-1, Vg.shape[2])
            if c < 0:                            # the reference grid: shared parameters only
                J = J[:, :ns]
            H, gr = J.T @ J, J.T @ r[seg].ravel()
            Hgg[:ns, :ns] += H[:ns, :ns]
            g_g[:ns] += gr[:ns]
            if c >= 0:
                Hgg[:ns, c:c + 6] += H[:ns, ns:]
                Hgg[c:c + 6, :ns] += H[ns:, :ns]
                Hgg[c:c + 6, c:c + 6] += H[ns:, ns:]
                g_g[c:c + 6] += gr[ns:]
        return Hgg, g_g


class _Normal:
    """Normal equations of one Gauss–Newton linearisation, split into ray blocks and the
    global (shared + pose) parameters, for damped solves by the Schur complement.

    Each ray's k parameters couple only to the global ones, so the (k × k) ray blocks
    are inverted independently and the reduced system on the g = shared + 6(K−1) global
    parameters is solved densely. The products are summed once per linearisation from
    each observation's own Jacobian rows (:meth:`_Param.blocks`: one ray, the shared
    parameters, one pose); each damping λ only re-inverts the blocks and re-forms the
    reduced matrix.
    """

    def __init__(self, par: "_Param", r: np.ndarray, V: np.ndarray, layout: "_Layout"):
        """r (M, 2) residuals and V (M, 2, k + ns + 6) Jacobian rows, both scaled;
        layout: where each product goes (the same for every linearisation of a problem)."""
        k, nr, g = par.k, par.prob.n_rays, layout.g
        self.k, self.nr, self.n = k, nr, par.n
        self.ridx = par.o_ray + np.arange(nr * k)
        self.gidx = layout.gidx
        Vr = V[:, :, :k]
        H = np.matmul(Vr.transpose(0, 2, 1), V)                           # (M, k, k + ns + 6)
        self.blocks = np.bincount(layout.rr, H[:, :, :k].ravel(), nr * k * k).reshape(nr, k, k)
        self.g_r = np.bincount(layout.rk, np.matmul(Vr.transpose(0, 2, 1), r[:, :, None]
                                                    ).ravel(), nr * k)
        self.Hgg, self.g_g = layout.global_sums(V[:, :, k:], r)
        self.dense = layout.dense
        Hrg = H[:, :, k:k + layout.ncols].ravel()
        if self.dense:
            self.Hrg = np.bincount(layout.rg, Hrg, nr * k * g).reshape(nr, k, g)
        else:
            self.Hrg = sp.csr_matrix((Hrg, divmod(layout.rg, g)), shape=(nr * k, g))

    def step(self, lam: float) -> np.ndarray:
        """Solution δ (n,) of (H + λ diag H) δ = −Jᵀr (global part by dense solve)."""
        k, nr = self.k, self.nr
        blocks = self.blocks.copy()
        dia = np.einsum("nii->ni", blocks)
        # the floor per parameter type (its largest diagonal entry over the rays): a floor
        # shared by lengths and angles would make the steps depend on the length unit
        blocks[:, np.arange(k), np.arange(k)] += lam * dia + 1e-12 * (dia.max(axis=0) + 1e-300)
        Hgg = self.Hgg.copy()
        Hgg[np.diag_indices_from(Hgg)] *= 1.0 + lam
        g_r = self.g_r.reshape(nr, k)
        if self.dense:                  # B = C Cᵀ, Z = C⁻¹ Hrg: S = Hgg − Zᵀ Z (a symmetric product)
            g = self.Hrg.shape[2]
            try:
                Ci = np.linalg.inv(np.linalg.cholesky(blocks))
            except np.linalg.LinAlgError:   # a block not numerically positive definite
                ev, E = np.linalg.eigh(blocks)
                ev = np.maximum(ev, 1e-15 * np.abs(ev).max(axis=1, keepdims=True) + 1e-300)
                Ci = E.transpose(0, 2, 1) / np.sqrt(ev)[:, :, None]
            Z = np.matmul(Ci, self.Hrg).reshape(nr * k, g)
            c = np.matmul(Ci, g_r[:, :, None]).ravel()                   # C⁻¹ g_r
            S = Hgg - Z.T @ Z
            rhs = -(self.g_g - Z.T @ c)
        else:
            Binv = sp.bsr_matrix((np.linalg.inv(blocks), np.arange(nr), np.arange(nr + 1)),
                                 shape=(nr * k, nr * k)).tocsr()
            Y = Binv @ self.Hrg
            S = Hgg - (self.Hrg.T @ Y).toarray()
            rhs = -(self.g_g - self.Hrg.T @ (Binv @ self.g_r))
        if len(self.gidx):
            try:
                dg = np.linalg.solve(S, rhs)
            except np.linalg.LinAlgError:
                dg = np.linalg.lstsq(S, rhs, rcond=None)[0]
        else:
            dg = np.zeros(0)
        if self.dense:                  # −B⁻¹ (g_r + Hrg dg) = −C⁻ᵀ (C⁻¹ g_r + Z dg)
            u = (c + Z @ dg).reshape(nr, k, 1)
            dr = -np.matmul(Ci.transpose(0, 2, 1), u)[:, :, 0]
        else:
            dr = -(Binv @ (self.g_r + self.Hrg @ dg)).reshape(nr, k)
        x = np.zeros(self.n)
        x[self.ridx] = dr.ravel()
        x[self.gidx] = dg
        return x


def _lm(prob, state, loss, f_scale, max_iter, ftol, xtol, progress, cancel):
    """Levenberg–Marquardt with Schur-complement steps, re-based at every accepted step
    (so each increment starts at 0 and the Jacobian is exact), IRLS for robust losses."""
    lam, nfev = 1e-4, 1
    par = _Param(prob, state)
    layout = _Layout(par)
    r = par.residuals_and_jac(np.zeros(par.n), False)[0]
    w, cost = _loss_weights(np.sum(r ** 2, axis=1), loss, f_scale)
    message, success = "maximum number of iterations reached", False
    for it in range(max_iter):
        if is_cancelled(cancel):
            raise Cancelled("cancelled")
        if progress is not None:
            progress(it, max_iter, "bundle adjustment")
        sw = np.sqrt(w)
        V = par.blocks(np.zeros(par.n), scale=sw)[1]
        normal = _Normal(par, r * sw[:, None], V, layout)
        improved = False
        while lam < 1e12:
            x = normal.step(lam)
            cand = par.state(x)
            par2 = _Param(prob, cand)
            r2 = par2.residuals_and_jac(np.zeros(par2.n), False)[0]
            nfev += 1
            w2, cost2 = _loss_weights(np.sum(r2 ** 2, axis=1), loss, f_scale)
            if np.isfinite(cost2) and cost2 <= cost:
                improved = True
                break
            lam *= 8.0
        if not improved:
            message, success = "no further decrease of the cost", True
            break
        rel = (cost - cost2) / max(cost, 1e-300)
        step = float(np.max(np.abs(x)))
        state, par, cost, w, r = cand, par2, cost2, w2, r2
        lam = max(lam / 4.0, 1e-10)
        if rel < ftol or step < xtol:
            message, success = "converged", True
            break
    return state, r, nfev, success, message


def bundle_adjust(prob: RayProblem, state: RayState, *, loss: str = "linear",
                  f_scale: float = 1.0, max_nfev: int | None = None, ftol: float = 1e-10,
                  xtol: float = 1e-10, gtol: float = 1e-10, solver: str = "schur",
                  jac: str = "analytic", atol: float = 1e-13, progress=None,
                  cancel=None) -> BundleResult:
    """Refine rays and poses by minimising the ray–point cost.

    prob: the observations; state: initial rays and poses (the reference grid's pose
    is kept as given). loss: robust loss ("linear", "soft_l1", "huber", "cauchy",
    "arctan") with scale ``f_scale`` (units of the weighted residual).
    solver: "schur" (default) — Levenberg–Marquardt whose steps eliminate the ray
    blocks exactly (Schur complement on the shared and pose parameters), the loss
    applied to each observation's residual length by IRLS; "scipy" — scipy's
    ``least_squares`` (trf, lsmr on the sparse Jacobian; the loss then applies per
    residual coordinate), with jac "analytic" (sparse, exact) or "2-point" (finite
    differences on the structure given as ``jac_sparsity``; slow, for checking).
    max_nfev: iterations (schur) or residual evaluations (scipy), default 100.
    atol: no iteration when the residual RMS is already below atol × max(1, |Q|max) (exact
    data: the solution is kept as it is, bit for bit).
    progress(done, total, message) is called per iteration / evaluation, and ``cancel``
    is checked there (raises core.jobs.Cancelled).
    Returns a BundleResult with the re-based state.
    """
    if loss not in LOSSES:
        raise BundleError(f"loss must be one of {', '.join(LOSSES)}, got {loss!r}")
    if state.kind != prob.kind:
        raise BundleError(f"state kind {state.kind!r} does not match problem kind {prob.kind!r}")
    check_problem(prob)
    par = _Param(prob, state)
    limit = max_nfev if max_nfev is not None else 100
    x0 = np.zeros(par.n)
    r0 = par.residuals_and_jac(x0, False)[0]
    scale = max(1.0, float(np.abs(prob.points).max()))
    if float(np.sqrt(np.mean(r0 ** 2))) <= atol * scale:
        return BundleResult(state, r0, float(0.5 * np.sum(r0 ** 2)), 1, True,
                            "residuals already at rounding level", par.n, 2 * prob.n_obs)
    if solver == "schur":
        new, res, nfev, ok, msg = _lm(prob, state, loss, f_scale, limit, ftol, xtol,
                                      progress, cancel)
        return BundleResult(new, res, float(0.5 * np.sum(res ** 2)), nfev, ok, msg, par.n,
                            2 * prob.n_obs)
    if solver != "scipy":
        raise BundleError(f"solver must be 'schur' or 'scipy', got {solver!r}")
    counter = {"n": 0}

    def fun(x):
        counter["n"] += 1
        if is_cancelled(cancel):
            raise Cancelled("cancelled")
        if progress is not None:
            progress(min(counter["n"], limit), limit, "bundle adjustment")
        return par.residuals_and_jac(x, False)[0].ravel()

    def jacf(x):
        return par.residuals_and_jac(x, True)[1]

    kw = dict(method="trf", loss=loss, f_scale=f_scale, ftol=ftol, xtol=xtol, gtol=gtol,
              max_nfev=limit, x_scale="jac")
    if jac == "analytic":
        sol = least_squares(fun, x0, jac=jacf, tr_solver="lsmr", **kw)
    elif jac == "2-point":
        sol = least_squares(fun, x0, jac="2-point", jac_sparsity=par.sparsity(),
                            tr_solver="lsmr", **kw)
    else:
        raise BundleError(f"jac must be 'analytic' or '2-point', got {jac!r}")
    new = par.state(sol.x)
    res = sol.fun.reshape(-1, 2)
    return BundleResult(new, res, float(0.5 * res.ravel() @ res.ravel()), int(sol.nfev),
                        bool(sol.success), str(sol.message), par.n, 2 * prob.n_obs)


def residuals(prob: RayProblem, state: RayState) -> np.ndarray:
    """(M, 2) (weighted) ray–point residuals of a state."""
    return _Param(prob, state).residuals_and_jac(np.zeros(_Param(prob, state).n), False)[0]


def jacobian(prob: RayProblem, state: RayState) -> sp.csr_matrix:
    """Sparse (2M, p) Jacobian of the (weighted) residuals at ``state``.

    Column order: shared (centre 3 | axis 4 | none), then n_rays blocks of
    KIND_RAY_PARAMS[kind], then 6 per non-reference grid in grid order (so(3) increment,
    then translation)."""
    par = _Param(prob, state)
    return par.residuals_and_jac(np.zeros(par.n), True)[1]


@dataclass(frozen=True)
class RayCovariance:
    """Marginal covariances from the Gauss–Newton normal equations σ²(JᵀJ)⁻¹.

    sigma: noise scale used (units of the weighted residual);
    shared: (s, s) of the centre / axis parameters (s = 3, 4 or 0);
    poses: (K-1, 6, 6) of each free grid (rotation vector, translation);
    rays: (n_rays, k, k) of each ray's local parameters (see :func:`jacobian`);
    global_: (g, g) joint covariance of shared + pose parameters;
    frames: (n_rays, 3, 3) the rays' local frames U (e1, e2, D) at which the
    parameters are defined: a ray's angle a tilts D towards −e2, b towards e1.
    rank_deficient: True when the reduced normal equations were near-singular.
    """

    sigma: float
    shared: np.ndarray
    poses: np.ndarray
    rays: np.ndarray
    global_: np.ndarray
    frames: np.ndarray
    rank_deficient: bool

    def direction_std_rad(self) -> np.ndarray:
        """(n_rays,) RMS angular standard deviation of each ray direction (rad)."""
        return np.sqrt(np.clip(self.rays[:, 0, 0] + self.rays[:, 1, 1], 0, None) / 2)


def covariance(prob: RayProblem, state: RayState, sigma: float | None = None,
               rtol: float = 1e-12) -> RayCovariance:
    """Marginal covariances of the bundle-adjustment parameters at ``state``.

    Ray blocks are eliminated by the Schur complement (each ray couples only to the
    shared and pose parameters). sigma: observation noise in weighted-residual units
    (None: estimated as sqrt(Σr² / (n − p))).
    """
    par = _Param(prob, state)
    r, J = par.residuals_and_jac(np.zeros(par.n), True)
    n, p = J.shape
    if sigma is None:
        sigma = float(np.sqrt(r.ravel() @ r.ravel() / max(n - p, 1)))
    H = (J.T @ J).tocsr()
    k, nr = par.k, prob.n_rays
    ridx = par.o_ray + np.arange(nr * k)
    gidx = np.concatenate([np.arange(par.ns), np.arange(par.o_pose, par.n)])
    blocks = np.zeros((nr, k, k))
    Hr = H[ridx][:, ridx].tocoo()
    bi = Hr.row // k
    same = bi == (Hr.col // k)
    np.add.at(blocks, (bi[same], Hr.row[same] % k, Hr.col[same] % k), Hr.data[same])
    eye = np.eye(k) * rtol * max(float(np.einsum("nii->n", blocks).max()), 1e-300)
    inv_b = np.linalg.inv(blocks + eye)
    Hrg = H[ridx][:, gidx].toarray().reshape(nr, k, len(gidx))
    Hgg = H[gidx][:, gidx].toarray()
    T = np.einsum("nij,njg->nig", inv_b, Hrg)                    # Hrr^-1 Hrg
    S = Hgg - np.einsum("nki,nkg->ig", Hrg, T)
    w, V = np.linalg.eigh(S)
    floor = rtol * max(float(w.max()), 1e-300) if len(w) else 0.0
    deficient = bool(len(w) and w.min() <= floor)
    winv = np.zeros_like(w)
    winv[w > floor] = 1.0 / w[w > floor]
    Cg = (V * winv) @ V.T
    Cr = inv_b + np.einsum("nig,gh,njh->nij", T, Cg, T)
    s2 = sigma ** 2
    ns = par.ns
    poses = np.stack([Cg[ns + 6 * i: ns + 6 * i + 6, ns + 6 * i: ns + 6 * i + 6]
                      for i in range(len(par.free))]) if len(par.free) else np.zeros((0, 6, 6))
    return RayCovariance(float(sigma), s2 * Cg[:ns, :ns], s2 * poses, s2 * Cr, s2 * Cg,
                         par.U, deficient)
