"""Linear estimation of lifted fundamental matrices (spec §2.3).

Recipe: lift both images, normalise each (similarity to centroid, mean distance √2,
lifted as T, T^ or Λ(T)), stack unit-norm rows ``kron(l1, l2)``, take the last right
singular vector, reshape row-major, enforce the catalogue rank, denormalise with
``F = L1^T F_n L2``.

Synopsis::

    fund = estimate_fundamental(px1, px2, "para", "persp")      # (N,2), (N,2) pixels
    fund.F            # (4,3): sturm4(px1) @ F @ px2_h ≈ 0
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from .errors import Degenerate, TooFewCorrespondences
from .fundamental import Fundamental, PairSpec, pair_spec
from .lifting import L_6TO4, homogeneous, lift, lift_homogeneous, lift_transform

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
    """Linear estimate of the lifted F of a pair (spec §2.3).

    px1, px2: (N,2) pixels of images 1 and 2; kind1, kind2: camera kinds (or a
    :class:`PairSpec` as kind1). centre1/centre2: optional (2,) normalisation centres (the
    known distortion centre of a division view, spec §2.3 step 2).
    Raises :class:`TooFewCorrespondences` below ``spec.min_n`` and :class:`Degenerate`
    when the design matrix has a null space of dimension > 1 (noise-free degenerate data).

    refine: after the linear solve and SVD rank enforcement (the papers' estimator,
    ``refine=False``), minimise the Sampson (first-order geometric) epipolar error over
    rank-r matrices ``F = A B^T`` (Levenberg–Marquardt). For 4×4 and 6×6 matrices the
    SVD truncation of a noisy linear estimate is far from the best rank-r matrix (tens
    of pixels), and this step brings the residual to the noise level. For para6 /
    division6 sides the 4-lift estimate, lifted by ``q^ = L x~``, is a second start.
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
    if refine and spec.structure == "generic" and len(p1) > spec.rank * sum(spec.shape):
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

    if r >= 3:  # rank-3 (hyperbolic) pairs: start also from the unconstrained Sampson fit
        F0 = starts[0] / np.linalg.norm(starts[0])
        sol = least_squares(
            lambda f: sampson_errors(f.reshape(m1, m2), l1, l2, J1, J2, s1, s2), F0.ravel(),
            jac=lambda f: sampson_errors(f.reshape(m1, m2), l1, l2, J1, J2, s1, s2,
                                         jacobian=True)[1].reshape(len(l1), -1),
            method="lm", xtol=1e-10, ftol=1e-10)
        starts = list(starts) + [sol.x.reshape(m1, m2)]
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
