"""Linear estimation of lifted fundamental matrices (docs/epipolar.md §2.3).

Recipe: lift both images, normalise each (similarity to centroid, mean distance √2,
lifted as T, T^ or Λ(T)), stack unit-norm rows ``kron(l1, l2)``, take the last right
singular vector, reshape row-major, enforce the catalogue rank, denormalise with
``F = L1^T F_n L2``.

Refinement (``refine=True``): Sampson LM over rank-r ``A B^T`` for the rank-2 pairs;
for the rank-3 persp · hyperbolic pairs a fit over eq. 31's factors (G = K^{-T} E, ξ,
H_c), started from a grid over the hyperbolic view's ξ, focal and principal point.

Synopsis::

    fund = estimate_fundamental(px1, px2, "para", "persp")      # (N,2), (N,2) pixels
    fund.F            # (4,3): sturm4(px1) @ F @ px2_h ≈ 0
    fit = fit_hyperbolic(px_persp, px_hyper, "persp", "hyper")  # F, G, ξ, H_c, leverage
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from core.geometry import rodrigues

from .curves import epipolar_residuals
from .errors import Degenerate, EpipolarError, TooFewCorrespondences
from .fundamental import Fundamental, PairSpec, pair_spec
from .lifting import D_TILDE, L_6TO4, homogeneous, lift, lift_homogeneous, lift_transform

# 6-lifted kinds whose 4-lift is exact or close: their 4-lift estimate seeds the refinement
_FOUR_LIFT_PROXY = {"para6": "para", "division6": "division"}


def normalising_transform(pixels: np.ndarray, centre: np.ndarray | None = None) -> np.ndarray:
    """(3,3) similarity ``q' = s (q − c)``: c the centroid (or ``centre``), mean distance √2.

    Isotropic and rotation-free, so it lifts to every lifting (T^ for the 4-lift).
    """
    p = np.asarray(pixels, float).reshape(-1, 2)
    c = p.mean(axis=0) if centre is None else np.asarray(centre, float).reshape(2)
    d = np.linalg.norm(p - c, axis=1).mean()
    s = np.sqrt(2) / d if d > 0 else 1.0
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def design_matrix(l1: np.ndarray, l2: np.ndarray) -> np.ndarray:
    """(N, m1·m2) rows ``kron(l1_i, l2_i)`` (row-major flattening of F), unit-normalised."""
    A = np.einsum("ni,nj->nij", l1, l2).reshape(len(l1), -1)
    n = np.linalg.norm(A, axis=1, keepdims=True)
    return A / np.where(n > 0, n, 1.0)


def enforce_rank(F: np.ndarray, rank: int) -> np.ndarray:
    """Nearest matrix of rank ``rank`` in the Frobenius norm (SVD truncation)."""
    U, s, Vt = np.linalg.svd(F, full_matrices=False)
    s[rank:] = 0
    return (U * s) @ Vt


_AFFINE_ENTRIES = np.array([2, 5, 6, 7, 8])  # (0,2),(1,2),(2,0),(2,1),(2,2) of a 3×3


def _check_pixels(px1, px2) -> tuple[np.ndarray, np.ndarray]:
    p1 = np.asarray(px1, float).reshape(-1, 2)
    p2 = np.asarray(px2, float).reshape(-1, 2)
    if len(p1) != len(p2):
        raise ValueError(f"{len(p1)} points in image 1 but {len(p2)} in image 2")
    if not (np.isfinite(p1).all() and np.isfinite(p2).all()):
        raise ValueError("correspondences contain NaN or infinite pixels")
    return p1, p2


def estimate_fundamental(px1: np.ndarray, px2: np.ndarray, kind1: str | PairSpec,
                         kind2: str | None = None, *, centre1=None, centre2=None,
                         check_degenerate: bool = True, refine: bool = True,
                         rank_constraint: bool = True) -> Fundamental:
    """Linear estimate of the lifted F of a pair (docs/epipolar.md §2.3).

    px1, px2: (N,2) pixels of images 1 and 2; kind1, kind2: camera kinds (or a
    :class:`PairSpec` as kind1). centre1/centre2: optional (2,) normalisation centres (the
    known distortion centre of a division view, docs/epipolar.md §2.3 step 2).
    Raises :class:`TooFewCorrespondences` below ``spec.min_n`` and :class:`Degenerate`
    when the design matrix has a null space of dimension > 1 (noise-free degenerate data).

    refine: after the linear solve and SVD rank enforcement (the papers' estimator,
    ``refine=False``), minimise the Sampson (first-order geometric) epipolar error over
    rank-r matrices ``F = A B^T`` (Levenberg–Marquardt). For 4×4 and 6×6 matrices the
    SVD truncation of a noisy linear estimate is far from the best rank-r matrix (tens
    of pixels), and this step brings the residual to the noise level. For para6 /
    division6 sides the 4-lift estimate, lifted by ``q^ = L x~``, is a second start.
    Rank-3 persp · hyperbolic pairs (more than 36 points) are refined over the factors
    of eq. 31 instead (:func:`fit_hyperbolic`): an arbitrary rank-3 6×6 matrix is no
    valid F, and the Sampson-optimal one is far off (1.1–1.4 σ).
    rank_constraint=False returns the unconstrained linear solution (no rank enforcement,
    no refinement): RANSAC scores these, since a truncated 4×4 / 6×6 is much worse.
    """
    spec = kind1 if isinstance(kind1, PairSpec) else pair_spec(kind1, kind2)
    p1, p2 = _check_pixels(px1, px2)
    if len(p1) < spec.min_n:
        raise TooFewCorrespondences(
            f"{spec.name} needs at least {spec.min_n} correspondences, got {len(p1)}")
    T1, T2 = normalising_transform(p1, centre1), normalising_transform(p2, centre2)
    L1, L2 = lift_transform(T1, spec.lift1), lift_transform(T2, spec.lift2)
    l1 = lift(p1, spec.lift1) @ L1.T
    l2 = lift(p2, spec.lift2) @ L2.T
    A = design_matrix(l1, l2)
    if spec.structure == "affine":
        A = A[:, _AFFINE_ENTRIES]
    _, s, Vt = np.linalg.svd(A, full_matrices=A.shape[0] < A.shape[1])
    if check_degenerate and A.shape[0] >= A.shape[1] - 1:
        s_full = np.concatenate([s, np.zeros(max(0, A.shape[1] - len(s)))])
        if s_full[-2] < 1e-10 * s_full[0]:
            k = int(np.sum(s_full < 1e-10 * s_full[0]))
            raise Degenerate(f"{spec.name}: the correspondences leave a {k}-dimensional "
                             "solution space (degenerate scene or motion)")
    f = Vt[-1]
    if spec.structure == "affine":
        Fn = np.zeros(9)
        Fn[_AFFINE_ENTRIES] = f
        Fn = Fn.reshape(3, 3)
    elif not rank_constraint:
        return Fundamental(L1.T @ f.reshape(spec.shape) @ L2, spec)
    else:
        Fn = enforce_rank(f.reshape(spec.shape), spec.rank)
    if refine and spec.rank >= 3 and len(p1) > spec.rank * sum(spec.shape):
        Fn = _refine_hyperbolic(Fn, p1, p2, T1, T2, spec)
    elif refine and spec.structure == "generic" and len(p1) > spec.rank * sum(spec.shape):
        starts = [Fn]
        if spec.kind1 in _FOUR_LIFT_PROXY or spec.kind2 in _FOUR_LIFT_PROXY:
            k1 = _FOUR_LIFT_PROXY.get(spec.kind1, spec.kind1)
            k2 = _FOUR_LIFT_PROXY.get(spec.kind2, spec.kind2)
            F4 = estimate_fundamental(p1, p2, k1, k2, centre1=centre1, centre2=centre2,
                                      check_degenerate=False, refine=True).F
            M1 = L_6TO4 if k1 != spec.kind1 else np.eye(spec.shape[0])
            M2 = L_6TO4 if k2 != spec.kind2 else np.eye(spec.shape[1])
            starts.append(np.linalg.solve(L1.T, M1.T @ F4 @ M2) @ np.linalg.inv(L2))
        Fn = _refine_sampson(starts, p1, p2, T1, T2, spec)
    return Fundamental(L1.T @ Fn @ L2, spec)


def _lift_jacobian(q: np.ndarray, lifting: str) -> np.ndarray:
    """(N, m, 2) derivatives of the lifting of (x, y, 1) with respect to x and y."""
    x, y = q[:, 0], q[:, 1]
    o, z = np.ones_like(x), np.zeros_like(x)
    if lifting == "plain":
        cols = ([o, z, z], [z, o, z])
    elif lifting == "sturm4":
        cols = ([2 * x, o, z, z], [2 * y, z, o, z])
    else:
        cols = ([2 * x, y, z, o, z, z], [z, x, 2 * y, z, o, z])
    return np.stack([np.stack(cols[0], 1), np.stack(cols[1], 1)], 2)


def sampson_errors(Fn: np.ndarray, l1, l2, J1, J2, s1: float, s2: float,
                   jacobian: bool = False):
    """(N,) signed Sampson errors in pixels of lifted normalised points (scale-invariant in F).

    l1, l2: (N, m) lifted normalised points; J1, J2: (N, m, 2) lifting Jacobians;
    s1, s2: the normalisations' scales (normalised units per pixel). With ``jacobian``
    also returns d e / d F (N, m1, m2).
    """
    u1, u2 = l2 @ Fn.T, l1 @ Fn  # (N, m1), (N, m2)
    c = (l1 * u1).sum(1)
    g1 = np.einsum("nik,ni->nk", J1, u1) * s1
    g2 = np.einsum("njk,nj->nk", J2, u2) * s2
    den = np.sqrt((g1 ** 2).sum(1) + (g2 ** 2).sum(1))
    den = np.where(den > 0, den, np.inf)
    e = c / den
    if not jacobian:
        return e
    # d c/dF = l1 l2^T ; d den/dF = (s1 (J1 g1) l2^T + s2 l1 (J2 g2)^T) / den
    a1 = np.einsum("nik,nk->ni", J1, g1) * s1
    a2 = np.einsum("njk,nk->nj", J2, g2) * s2
    dden = (np.einsum("ni,nj->nij", a1, l2) + np.einsum("ni,nj->nij", l1, a2)) / den[:, None, None]
    G = np.einsum("ni,nj->nij", l1, l2) / den[:, None, None] - (e / den)[:, None, None] * dden
    return e, G


def _refine_sampson(starts, p1, p2, T1, T2, spec: PairSpec) -> np.ndarray:
    q1, q2 = homogeneous(p1) @ T1.T, homogeneous(p2) @ T2.T
    l1, l2 = lift_homogeneous(q1, spec.lift1), lift_homogeneous(q2, spec.lift2)
    J1, J2 = _lift_jacobian(q1, spec.lift1), _lift_jacobian(q2, spec.lift2)
    (m1, m2), r = spec.shape, spec.rank
    s1, s2 = T1[0, 0], T2[0, 0]

    def split(x):
        return x[:m1 * r].reshape(m1, r), x[m1 * r:].reshape(m2, r)

    def fun(x):
        A, B = split(x)
        return sampson_errors(A @ B.T, l1, l2, J1, J2, s1, s2)

    def jac(x):
        A, B = split(x)
        G = sampson_errors(A @ B.T, l1, l2, J1, J2, s1, s2, jacobian=True)[1]
        return np.hstack([(G @ B).reshape(len(G), -1),
                          np.einsum("nij,ik->njk", G, A).reshape(len(G), -1)])

    best, best_cost = None, np.inf
    for F0 in starts:
        U, S, Vt = np.linalg.svd(F0 / np.linalg.norm(F0))
        x0 = np.concatenate([(U[:, :r] * np.sqrt(S[:r])).ravel(),
                             (Vt[:r].T * np.sqrt(S[:r])).ravel()])
        sol = least_squares(fun, x0, jac=jac, method="lm", xtol=1e-12, ftol=1e-12)
        if sol.cost < best_cost:
            A, B = split(sol.x)
            best, best_cost = A @ B.T, sol.cost
    return best / np.linalg.norm(best)


# --- rank-3 perspective · hyperbolic pairs: refinement over the factors of eq. 31 --------
#: start grid of the hyperbolic view (normalised image units): mirror ξ, focal, principal point
_HYPER_XI = (0.3, 0.6, 0.9)
_HYPER_FOCAL = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
_HYPER_CENTRE = np.arange(-4.0, 4.5, 1.0)
_HYPER_GRID_POINTS = 200   # correspondences used to rank the grid (evenly spaced subset)
_HYPER_STARTS = 2          # best grid points refined
_NAN_PENALTY_PX = 10.0     # residual counted for a correspondence whose curve is undefined


_GAMMA = np.zeros((6, 3, 3))  # Γ(a, b)_k = Σ _GAMMA[k, p, q] a_p b_q
for _k, (_p, _q) in enumerate([(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)]):
    _GAMMA[_k, _p, _q] += 0.5
    _GAMMA[_k, _q, _p] += 0.5
_PAIRS = (np.array([0, 0, 1, 0, 1, 2]), np.array([0, 1, 1, 2, 2, 2]))


def _lifted(M: np.ndarray) -> np.ndarray:
    """Λ(M) (..., 6, 6) of 3×3 matrices M (..., 3, 3), batched (eq. 17)."""
    Mi, Mj = M[..., :, _PAIRS[0]], M[..., :, _PAIRS[1]]
    return np.einsum("kpq,...pc,...qc->...kc", _GAMMA, Mi, Mj) * D_TILDE.diagonal()


def _hyper_F(G: np.ndarray, xi: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Batched :func:`hyper_fundamental`: G, H (..., 3, 3), xi (...,) -> (..., 6, 6)."""
    xi = np.asarray(xi, float)
    a, b = 1 - xi * xi, -xi * xi
    Dt = np.zeros(xi.shape + (6, 6))  # Δ~_c(ξ)^T
    for k in range(3):
        Dt[..., k, k] = a
    for k in range(3, 6):
        Dt[..., k, k] = 1.0
    Dt[..., 5, 0] = Dt[..., 5, 2] = b
    return D_TILDE @ _lifted(G) @ Dt @ _lifted(np.linalg.inv(H))


def hyper_fundamental(G: np.ndarray, xi: float, Hc: np.ndarray) -> np.ndarray:
    """Eq. 31 in factored form, (6,6): ``F = D~ Λ(G) Δ~_c(ξ)^T Λ(H_c)^{-1}``, ``y~^T F x~' = 0``.

    y: perspective pixels, x': hyperbolic pixels (both Veronese-lifted). G (3,3), rank 2,
    is ``K_y^{-T} E``: the perspective epipolar line of a ray x (hyperbolic camera frame)
    is ``G x``; xi the mirror parameter; Hc (3,3) the hyperbolic collineation. Equal to
    ``K~_y^{-T} D~ E~ Δ~_c^T H~_c^{-1}`` since ``Λ(K)^{-T} D~ = D~ Λ(K^{-T})`` and
    ``Λ(A) Λ(B) = Λ(AB)`` (eq. 18). 13 dof: G (7), H_c upper triangular (5), ξ (1).
    """
    return _hyper_F(np.asarray(G, float), xi, np.asarray(Hc, float))


class _HyperParams:
    """13 parameters of eq. 31 around a base: rotation increments of G's singular frames
    (3 + 3), its second singular value (the first is 1), z with ξ = sin² z (so that
    0 ≤ ξ ≤ 1, a hyperbolic, parabolic or perspective view), and H_c's five entries."""

    def __init__(self, G: np.ndarray, xi: float, H: np.ndarray):
        U, S, Vt = np.linalg.svd(G)
        self.U, self.V = U, Vt.T
        H = H / H[2, 2]
        self.x0 = np.array([0, 0, 0, 0, 0, 0, S[1] / S[0], np.arcsin(np.sqrt(xi)),
                            H[0, 0], H[0, 1], H[0, 2], H[1, 1], H[1, 2]], float)

    def F_factors(self, x: np.ndarray):
        """(G, ξ, H) of parameter vectors x (..., 13)."""
        x = np.asarray(x, float)
        S = np.zeros(x.shape[:-1] + (3, 3))
        S[..., 0, 0], S[..., 1, 1] = 1.0, x[..., 6]
        G = self.U @ rodrigues(x[..., 0:3]) @ S @ np.swapaxes(self.V @ rodrigues(x[..., 3:6]),
                                                                -1, -2)
        H = np.zeros(x.shape[:-1] + (3, 3))
        H[..., 0, :] = x[..., 8:11]
        H[..., 1, 1:] = x[..., 11:13]
        H[..., 2, 2] = 1.0
        return G, np.sin(x[..., 7]) ** 2, H

    def F(self, x: np.ndarray) -> np.ndarray:
        """(..., 6, 6) F of parameter vectors x (..., 13)."""
        return _hyper_F(*self.F_factors(x))

    def F_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """F (6,6) and dF/dx (36, 13) by forward differences."""
        h = 1e-7 * np.maximum(1.0, np.abs(x))
        X = np.vstack([x, x + np.diag(h)])
        Fs = self.F(X)
        return Fs[0], ((Fs[1:] - Fs[0]).reshape(len(x), 36) / h[:, None]).T


def _hyper_grid_starts(q1: np.ndarray, q2: np.ndarray, count: int) -> list:
    """The ``count`` best (G, ξ, H) of a grid over the hyperbolic view's ξ, focal and
    principal point (normalised units, skew 0, unit aspect).

    q1 (N,3) normalised perspective points, q2 (N,3) normalised hyperbolic points. For
    each grid point the forward rays x+ of q2 (eqs. 22–23) give G by the 8-point solve of
    ``q1^T G x+ = 0`` (rank 2 enforced); the grid is ranked by the perspective-side
    distances of q1 to its epipolar lines ``G x+``.
    """
    if len(q1) > _HYPER_GRID_POINTS:
        keep = np.linspace(0, len(q1) - 1, _HYPER_GRID_POINTS).round().astype(int)
        q1, q2 = q1[keep], q2[keep]
    xi, f, u, v = (a.ravel() for a in np.meshgrid(_HYPER_XI, _HYPER_FOCAL, _HYPER_CENTRE,
                                                  _HYPER_CENTRE, indexing="ij"))
    mx = (q2[None, :, 0] - u[:, None] * q2[None, :, 2]) / f[:, None]
    my = (q2[None, :, 1] - v[:, None] * q2[None, :, 2]) / f[:, None]
    mz = np.broadcast_to(q2[None, :, 2], mx.shape)
    xb = xi[:, None]
    lam = (mz * xb + np.sqrt(mz ** 2 + (1 - xb ** 2) * (mx ** 2 + my ** 2))) / (
        mx ** 2 + my ** 2 + mz ** 2)
    xp = np.stack([lam * mx, lam * my, lam * mz - xb], axis=-1)          # (B, N, 3)
    A = np.einsum("ni,bnj->bnij", q1, xp).reshape(len(xi), len(q1), 9)
    A /= np.linalg.norm(A, axis=2, keepdims=True)
    G = np.linalg.eigh(np.einsum("bni,bnj->bij", A, A))[1][:, :, 0].reshape(-1, 3, 3)
    U, S, Vt = np.linalg.svd(G)
    S[:, 2] = 0
    G = np.einsum("bij,bj,bjk->bik", U, S, Vt)
    lines = np.einsum("bij,bnj->bni", G, xp)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.einsum("ni,bni->bn", q1, lines) / np.hypot(lines[..., 0], lines[..., 1])
    cost = np.where(np.isfinite(d), d * d, np.inf).sum(axis=1)
    best = np.argsort(cost)[:count]
    return [(G[b], xi[b], np.array([[f[b], 0.0, u[b]], [0.0, f[b], v[b]], [0.0, 0.0, 1.0]]))
            for b in best]


@dataclass(frozen=True)
class HyperbolicFit:
    """A perspective · hyperbolic F fitted over the factors of eq. 31, in the pair's order.

    fundamental: the (6,6) F; G (3,3) unit-norm ``K_y^{-T} E`` (pixels); xi (0 ≤ ξ ≤ 1)
    and Hc (3,3), ``Hc[2,2] = 1``, the hyperbolic view's mirror parameter and collineation
    (pixels). All exact on noise-free data; under noise ξ and Hc are poorly determined
    when the view covers a narrow field (ξ trades against the focal length: on the demo
    scene at σ = 0.5 px the fit ends near ξ = 1 with the same residual), so they are a
    by-product, not a calibration. residuals (N,) signed Sampson errors (px); leverage
    (N,) diagonal of the hat matrix of the 13-parameter fit (mean 13/N; a match of
    leverage near 1 is fitted whatever it is).
    """

    fundamental: Fundamental
    G: np.ndarray
    xi: float
    Hc: np.ndarray
    residuals: np.ndarray
    leverage: np.ndarray


def _fit_hyperbolic(p1, p2, T1, T2):
    """Structured fit, perspective image first: (F_n (6,6), G_n, ξ, H_n, residuals, leverage).

    Starts from :func:`_hyper_grid_starts`; Levenberg–Marquardt over :class:`_HyperParams`
    on the Sampson errors in pixels (on a valid F these are the first-order curve
    distances); the start reaching the smallest cost wins.
    """
    q1, q2 = homogeneous(p1) @ T1.T, homogeneous(p2) @ T2.T
    l1, l2 = lift_homogeneous(q1, "veronese6"), lift_homogeneous(q2, "veronese6")
    J1, J2 = _lift_jacobian(q1, "veronese6"), _lift_jacobian(q2, "veronese6")
    s1, s2 = T1[0, 0], T2[0, 0]
    best = None
    for G0, xi0, H0 in _hyper_grid_starts(q1, q2, _HYPER_STARTS):
        par = _HyperParams(G0, xi0, H0)

        def fun(x, par=par):
            return sampson_errors(par.F(x), l1, l2, J1, J2, s1, s2)

        def jac(x, par=par):
            F0, D = par.F_jacobian(x)
            Gs = sampson_errors(F0, l1, l2, J1, J2, s1, s2, jacobian=True)[1]
            return Gs.reshape(len(l1), -1) @ D

        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            sol = least_squares(fun, par.x0, jac=jac, method="lm", max_nfev=100)
        if np.isfinite(sol.cost) and (best is None or sol.cost < best[0]):
            best = (sol.cost, par, sol.x, jac(sol.x), sol.fun)
    if best is None:
        raise Degenerate("persp·hyper: the structured refinement found no finite solution")
    _, par, x, J, res = best
    U, S, _ = np.linalg.svd(J, full_matrices=False)
    k = int(np.sum(S > 1e-10 * S[0]))
    F = par.F(x)
    G, xi, H = par.F_factors(x)
    return F / np.linalg.norm(F), G, xi, H, res, (U[:, :k] ** 2).sum(axis=1)


def _refine_hyperbolic(Fn, p1, p2, T1, T2, spec: PairSpec) -> np.ndarray:
    """Refine a rank-3 persp · hyperbolic F (normalised coordinates) over eq. 31's factors.

    Rank-3 6×6 matrices (26 dof) are a much larger set than the valid F's (13 dof); away
    from it the perspective-side curve is no longer a line pair, and minimising the Sampson
    or even the true curve distance over all rank-3 matrices ends at 1.1–1.4 σ with an F
    far from the truth on the noise-free points. Here F = D~ Λ(G) Δ~_c(ξ)^T Λ(H)^{-1}
    (:func:`hyper_fundamental`) is fitted directly (:func:`_fit_hyperbolic`): starts from
    a grid over (ξ, focal, principal point) with G from the 8-point solve on the forward
    rays, then Levenberg–Marquardt.
    The result, or the linear estimate when it has the smaller sum of squared curve
    distances (noise-free data, where the linear solve is exact), is returned.
    """
    flip = spec.kind1 == "hyper"
    if flip:
        Fn, p1, p2, T1, T2 = Fn.T, p2, p1, T2, T1
    candidates = [Fn / np.linalg.norm(Fn), _fit_hyperbolic(p1, p2, T1, T2)[0]]
    pspec = pair_spec("persp", "hyper")
    L1, L2 = lift_transform(T1, "veronese6"), lift_transform(T2, "veronese6")
    lifted = (lift(p1, "veronese6"), lift(p2, "veronese6"))

    def cost(F):
        try:
            e = epipolar_residuals(Fundamental(L1.T @ F @ L2, pspec), p1, p2, lifted)[2]
        except EpipolarError:
            return np.inf
        return float(np.sum(np.where(np.isfinite(e), e, _NAN_PENALTY_PX) ** 2))

    best = min(candidates, key=cost)
    return best.T if flip else best


def fit_hyperbolic(px1: np.ndarray, px2: np.ndarray, kind1: str | PairSpec,
                   kind2: str | None = None) -> HyperbolicFit:
    """Fit the F of a perspective · hyperbolic pair (either order) over eq. 31's factors.

    px1, px2: (N,2) pixels, N > 36. What :func:`estimate_fundamental` does for these
    pairs, without the comparison with the linear estimate, and with the fitted factors
    and the per-match leverage (RANSAC uses it to drop wrong matches the fit bends to).
    """
    spec = kind1 if isinstance(kind1, PairSpec) else pair_spec(kind1, kind2)
    if spec.rank < 3:
        raise ValueError(f"{spec.name} is not a perspective · hyperbolic pair")
    p1, p2 = _check_pixels(px1, px2)
    if len(p1) <= spec.rank * sum(spec.shape):
        raise TooFewCorrespondences(f"{spec.name}: the structured fit needs more than "
                                    f"{spec.rank * sum(spec.shape)} correspondences, got {len(p1)}")
    flip = spec.kind1 == "hyper"
    py, px = (p2, p1) if flip else (p1, p2)
    Ty, Tx = normalising_transform(py), normalising_transform(px)
    Fn, Gn, xi, Hn, res, lev = _fit_hyperbolic(py, px, Ty, Tx)
    F = lift_transform(Ty, "veronese6").T @ Fn @ lift_transform(Tx, "veronese6")
    G = Ty.T @ Gn
    H = np.linalg.solve(Tx, Hn)
    return HyperbolicFit(Fundamental(F.T if flip else F, spec), G / np.linalg.norm(G),
                         float(xi), H / H[2, 2], res, lev)
