"""Pose of a known object against calibrated rays (spec §7.3; the calibration's chaining,
spec §5.2, calls it through :mod:`core.calib.pose`).

A target point X = R Q + t must lie on its ray (A, B), rays in the camera's model frame.

* **Minimal case** (:func:`pose_p3r`, :func:`pose_p3r_ransac`): 3 rays and the 3 known
  distances give ‖A_i + λ_i B_i − A_j − λ_j B_j‖² = d_ij², three quadrics in the depths λ.
  Hidden variable λ1: the resultant in λ2 of the (1,2) and (2,3) equations, then its
  resultant in λ3 with the (1,3) one, is a univariate polynomial of degree 8 in λ1; it is
  sampled at 9 Chebyshev nodes (each value a product over the conjugate roots of the
  monic quadratics), interpolated exactly and solved (``Chebyshev.roots``). Each real root
  gives λ2, λ3 by back-substitution, polished by Newton steps on the three equations, and
  the pose by Kabsch (proper rotation) of Q onto the three ray points. Up to 8 poses;
  RANSAC keeps the one that the other points confirm (no "in front of the camera" test:
  it does not carry over to non-central rays).
* **Linear pose for many points** (:func:`pose_from_rays`): [B]× (R Q + t) = [B]× A is
  linear in (r1, r2, t) for a planar target (9 unknowns, ≥ 5 points), in (R, t) for a 3D
  one (12 unknowns, ≥ 6 points). Non-central (and axial) rays: inhomogeneous, metric pose.
  Central rays (all A = O): homogeneous in (r1, r2, t − O); the SVD null vector is scaled to
  ‖r1‖ = ‖r2‖ = 1 on average and its sign chosen so the points lie on the positive
  half-rays B·(X − O) > 0. Nearly central rays (cond > ``COND_NEARLY_CENTRAL``): the
  central variant with the fitted centre is tried too, and the better refined pose kept.
  Then orthonormalised and refined on the ray–point cost Σ ‖(I − B Bᵀ)(R Q + t − A)‖²
  (scipy least_squares).

Synopsis::

    R, t = pose_from_rays(origins, directions, target_points, kind="central")
    R, t, inliers = pose_from_rays_ransac(o, d, Q, kind="noncentral", threshold=0.5, seed=0)
    poses = pose_p3r(o[:3], d[:3], Q[:3])                  # up to 8 (R, t)
    R, t, inliers = pose_p3r_ransac(o, d, Q, threshold=0.1, seed=0)
"""
from __future__ import annotations

import numpy as np

from core.geometry import rodrigues, skew

from .errors import SfmError
from .motion import nullity, project_so3
from .ransac import ransac
from .triangulate import midpoint

COND_NEARLY_CENTRAL = 1e7


def _planar_pose(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3×3 [r1 r2 t] (r1, r2 nearly orthonormal) → (R (3, 3) in SO(3), t (3,))."""
    U, _, Vt = np.linalg.svd(P[:, :2], full_matrices=False)
    r12 = U @ Vt
    return np.column_stack([r12, np.cross(r12[:, 0], r12[:, 1])]), P[:, 2].copy()


def _design(Q: np.ndarray, B: np.ndarray, planar: bool) -> np.ndarray:
    """Rows (3N, 9 or 12) of [B]× (R Q + t) in the unknowns [r1, r2, (r3,) t] (column blocks)."""
    S = skew(B)
    cols = [S * Q[:, 0, None, None], S * Q[:, 1, None, None]]
    if not planar:
        cols.append(S * Q[:, 2, None, None])
    cols.append(S)
    return np.concatenate(cols, axis=2).reshape(-1, 3 * len(cols))


def _unpack(x: np.ndarray, planar: bool):
    """Unknown vector → (R (3,3) in SO(3), t (3,))."""
    if planar:
        P = np.column_stack([x[0:3], x[3:6], x[6:9]])
        return _planar_pose(P)
    M = np.column_stack([x[0:3], x[3:6], x[6:9]])
    return project_so3(M), x[9:12].copy()


def linear_noncentral(o, d, Q, planar):
    """Inhomogeneous linear pose (R, t, cond of the system) of points Q (N, 3) on rays (o, d)."""
    A = _design(Q, d, planar)
    b = np.einsum("nij,nj->ni", skew(d), o).reshape(-1)
    s = np.linalg.svd(A, compute_uv=False)
    cond = s[0] / max(s[-1], 1e-300)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    R, t = _unpack(x, planar)
    return R, t, cond


def _rms_radius(Q: np.ndarray) -> float:
    """RMS distance of points Q (N, 3) from their centroid (1 when it is 0 or undefined):
    the length unit the pose solvers work in, so that they do not depend on the target's."""
    r = float(np.sqrt(np.mean(np.sum((Q - Q.mean(axis=0)) ** 2, axis=1)))) if len(Q) else 0.0
    return r if np.isfinite(r) and r > 0 else 1.0


def linear_central(O, d, Q, planar):
    """Homogeneous linear pose (R, t) of Q (N, 3) on central rays from O (3,) along d (N, 3),
    solved with the points in units of :func:`_rms_radius` (the system's columns mix Q with
    1: unscaled, its null vector would depend on the length unit)."""
    size = _rms_radius(Q)
    Q = Q / size
    A = _design(Q, d, planar)
    k, _, Vt = nullity(A)
    if k > 1:
        raise SfmError("central pose: the homogeneous system has nullity > 1 "
                                      "(too few or collinear points)")
    x = Vt[-1]
    if planar:
        x = x * 2.0 / (np.linalg.norm(x[0:3]) + np.linalg.norm(x[3:6]))
    else:
        x = x * 3.0 / np.sum(np.linalg.norm(x[0:9].reshape(3, 3), axis=0))
    X = Q[:, 0:1] * x[0:3] + Q[:, 1:2] * x[3:6] + (0 if planar else Q[:, 2:3] * x[6:9]) + x[-3:]
    if np.sum(np.einsum("ni,ni->n", X, d) > 0) < 0.5 * len(Q):
        x = -x                                           # positive half-rays
    R, tO = _unpack(x, planar)
    if not planar and np.linalg.det(np.column_stack([x[0:3], x[3:6], x[6:9]])) < 0:
        raise SfmError(
            "central pose: the points fit the rays only as a mirror image")
    return R, tO * size + O


def ray_point_residuals(R, t, o, d, Q) -> np.ndarray:
    """(N, 3) residuals (I - d dᵀ)(R Q + t - o) of target points Q (N,3) against rays."""
    w = Q @ R.T + t - o
    return w - np.einsum("ni,ni->n", w, d)[:, None] * d


def refine_pose_rays(R, t, o, d, Q, loss: str = "linear", f_scale: float = 1.0):
    """Ray–point refinement of one pose (scipy least_squares, rotation-vector increments;
    lengths in units of the points' RMS radius, so that the result does not depend on
    the length unit).

    Returns (R, t, cost = RMS ray–point distance in target units).
    """
    from scipy.optimize import least_squares      # loads slowly: only when a pose is refined

    size = _rms_radius(Q)                                      # solved unit-free

    def fun(v):
        Rk = rodrigues(v[:3]) @ R
        return ray_point_residuals(Rk, v[3:] * size + t, o, d, Q).ravel() / size
    sol = least_squares(fun, np.zeros(6), loss=loss, f_scale=f_scale / size, x_scale="jac")
    Rn = rodrigues(sol.x[:3]) @ R
    tn = t + sol.x[3:] * size
    rms = float(np.sqrt(np.mean(np.sum(ray_point_residuals(Rn, tn, o, d, Q) ** 2, 1))))
    return Rn, tn, rms


def _prepare(origins, directions, target_points, planar):
    o = np.asarray(origins, float).reshape(-1, 3)
    d = np.asarray(directions, float).reshape(-1, 3)
    Q = np.asarray(target_points, float).reshape(-1, 3)
    if not (len(o) == len(d) == len(Q)):
        raise SfmError("pose_from_rays: origins, directions and target points "
                                      "differ in length")
    ok = np.isfinite(o).all(1) & np.isfinite(d).all(1) & np.isfinite(Q).all(1)
    o, d, Q = o[ok], d[ok] / np.linalg.norm(d[ok], axis=1, keepdims=True), Q[ok]
    if planar is None:
        planar = bool(len(Q) and np.abs(Q[:, 2]).max() <= 1e-9 * (1 + np.abs(Q).max()))
    return o, d, Q, planar


def pose_from_rays(origins, directions, target_points, kind: str = "noncentral",
                   planar: bool | None = None, refine: bool = True):
    """Pose (R, t) of a target from its points' rays: X = R Q + t on ray (o, d).

    origins (N,3), directions (N,3) (model frame; NaN rows skipped), target_points
    (N,3) target coordinates; kind: "central" (homogeneous system, centre = mean
    origin), "axial" or "noncentral" (inhomogeneous); planar: target has Z = 0
    (default: detected). refine: ray–point least-squares refinement.
    Returns (R (3,3), t (3,)). Raises SfmError for too few points
    (central: 4 planar / 6 3D; otherwise 5 planar / 6 3D) or a singular system.
    """
    o, d, Q, planar = _prepare(origins, directions, target_points, planar)
    central = kind == "central"
    need = (4 if planar else 6) if central else (5 if planar else 6)
    if len(Q) < need:
        raise SfmError(f"pose estimation: {len(Q)} points with rays, at least "
                                      f"{need} needed")
    Q0 = Q.mean(0)
    Qc = Q - Q0 if not planar else Q - np.array([Q0[0], Q0[1], 0.0])
    shift = Q - Qc                                   # target-frame shift (conditioning)
    cands = []
    if central:
        O = o.mean(0)
        cands.append(linear_central(O, d, Qc, planar))
    else:
        R, t, cond = linear_noncentral(o, d, Qc, planar)
        cands.append((R, t))
        if cond > COND_NEARLY_CENTRAL:
            O = midpoint(o[None], d[None])[0]
            if np.all(np.isfinite(O)):
                cands.append(linear_central(O, d, Qc, planar))
    best = None
    for R, t in cands:
        if refine:
            R, t, cost = refine_pose_rays(R, t, o, d, Qc)
        else:
            cost = float(np.sqrt(np.mean(np.sum(ray_point_residuals(R, t, o, d, Qc) ** 2, 1))))
        if best is None or cost < best[2]:
            best = (R, t, cost)
    R, t, _ = best
    return R, t - R @ shift[0]


def pose_from_rays_ransac(origins, directions, target_points, kind: str = "noncentral",
                          threshold: float = 1.0, seed: int = 0, planar: bool | None = None,
                          max_iters: int = 500, confidence: float = 0.999):
    """Robust pose: LO-RANSAC over minimal linear samples, scored by ray–point distance.

    threshold: inlier ray–point distance (target units). Returns (R (3,3), t (3,),
    inliers (N,) bool over the given rows; NaN rows are never inliers).
    Raises SfmError when no sample gives enough inliers.
    """
    o_all = np.asarray(origins, float).reshape(-1, 3)
    d_all = np.asarray(directions, float).reshape(-1, 3)
    Q_all = np.asarray(target_points, float).reshape(-1, 3)
    ok = np.isfinite(o_all).all(1) & np.isfinite(d_all).all(1) & np.isfinite(Q_all).all(1)
    o, d, Q, planar = _prepare(o_all, d_all, Q_all, planar)
    central = kind == "central"
    m = (5 if planar else 6) if central else (6 if planar else 7)

    def fit(idx):
        return pose_from_rays(o[idx], d[idx], Q[idx], kind, planar, refine=len(idx) > m)

    def residuals(model):
        R, t = model
        return np.linalg.norm(ray_point_residuals(R, t, o, d, Q), axis=1)

    model, inl = ransac(len(Q), m, lambda idx: [fit(idx)], residuals, threshold, seed=seed,
                        max_iters=max_iters, confidence=confidence)
    inliers = np.zeros(len(o_all), bool)
    inliers[np.flatnonzero(ok)[inl]] = True
    return model[0], model[1], inliers


# --- the minimal 3-ray case ---------------------------------------------------------------
def _kabsch(Q: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) of the proper rigid motion minimising Σ ‖R Q_i + t − P_i‖² (Q, P (n, 3))."""
    qc, pc = Q.mean(0), P.mean(0)
    R = project_so3((P - pc).T @ (Q - qc))
    return R, pc - R @ qc


def _quadrics(A, B, Q):
    """Coefficients of the three depth equations λi² − 2 c λi λj + λj² + 2 λi Bi·w − 2 λj Bj·w
    + |w|² − dij² = 0 (w = Ai − Aj), as dict (i, j) → (c, Bi·w, Bj·w, |w|² − dij²)."""
    out = {}
    for i, j in ((0, 1), (0, 2), (1, 2)):
        w = A[i] - A[j]
        out[i, j] = (B[i] @ B[j], B[i] @ w, B[j] @ w, w @ w - np.sum((Q[i] - Q[j]) ** 2))
    return out


def _in_j(q, li):
    """(b, c) of the monic quadratic λj² + b λj + c of equation q for a known λi."""
    c, bi, bj, k = q
    return -2 * bj - 2 * c * li, li * li + 2 * li * bi + k


def _resultant(eq, l1: float) -> float:
    """Degree-8 resultant F(λ1): Π over the λ3 roots s of eq13 of Π over the λ2 roots r of
    eq12 of eq23(r, s) (products over conjugate roots: real)."""
    r = np.roots([1.0, *_in_j(eq[0, 1], l1)]).astype(complex)
    s = np.roots([1.0, *_in_j(eq[0, 2], l1)]).astype(complex)
    val = 1.0 + 0j
    for ri in r:
        for si in s:
            val *= _depth_eq(eq[1, 2], ri, si)
    return float(val.real)


def pose_p3r(origins, directions, target_points) -> list[tuple[np.ndarray, np.ndarray]]:
    """Up to 8 poses (R, t) putting 3 target points (3, 3) on 3 rays (3, 3) (module docstring)."""
    A = np.asarray(origins, float).reshape(3, 3)
    B = np.asarray(directions, float).reshape(3, 3)
    B = B / np.linalg.norm(B, axis=1, keepdims=True)
    Q = np.asarray(target_points, float).reshape(3, 3)
    if np.linalg.norm(np.cross(Q[1] - Q[0], Q[2] - Q[0])) <= 1e-12 * np.ptp(Q) ** 2:
        raise SfmError("3-ray pose: the 3 target points are collinear")
    eq = _quadrics(A, B, Q)
    ang = max(np.arccos(np.clip(eq[0, 1][0], -1, 1)), np.arccos(np.clip(eq[0, 2][0], -1, 1)))
    L = 2 * np.ptp(Q, axis=0).max() / max(ang, 1e-3) + np.ptp(A, axis=0).max()
    nodes = L * np.cos(np.pi * (np.arange(9) + 0.5) / 9)
    cheb = np.polynomial.Chebyshev.fit(nodes, [_resultant(eq, x) for x in nodes], 8,
                                       domain=[-L, L])
    roots = cheb.roots()
    roots = roots[np.abs(roots.imag) <= 1e-3 * L].real
    poses = []
    for l1 in roots:
        l2s = np.roots([1.0, *_in_j(eq[0, 1], l1)]).real
        l3s = np.roots([1.0, *_in_j(eq[0, 2], l1)]).real
        _, l2, l3 = min(((abs(_depth_eq(eq[1, 2], a, b)), a, b) for a in l2s for b in l3s),
                        key=lambda x: x[0])
        lam, res = _polish(eq, np.array([l1, l2, l3]))
        if res <= 1e-6 * (1.0 + np.abs(eq[0, 1][3]) + np.abs(eq[1, 2][3])):
            poses.append(_kabsch(Q, A + lam[:, None] * B))
    return poses


def _polish(eq, lam: np.ndarray, steps: int = 8):
    """Newton steps on the three depth equations; returns (λ (3,), max |equation|)."""
    pairs = ((0, 1), (0, 2), (1, 2))

    def value(x):
        return np.array([_depth_eq(eq[i, j], x[i], x[j]) for i, j in pairs])
    for _ in range(steps):
        J = np.zeros((3, 3))
        for r, (i, j) in enumerate(pairs):
            c, bi, bj, _ = eq[i, j]
            J[r, i] = 2 * lam[i] - 2 * c * lam[j] + 2 * bi
            J[r, j] = 2 * lam[j] - 2 * c * lam[i] - 2 * bj
        try:
            lam = lam - np.linalg.solve(J, value(lam))
        except np.linalg.LinAlgError:
            break
    return lam, float(np.abs(value(lam)).max())


def _depth_eq(q, li, lj):
    """Value of the (i, j) depth equation at depths li, lj (real or complex)."""
    c, bi, bj, k = q
    return li * li - 2 * c * li * lj + lj * lj + 2 * li * bi - 2 * lj * bj + k


def pose_p3r_ransac(origins, directions, target_points, threshold: float, seed: int = 0,
                    max_iters: int = 1000, confidence: float = 0.999):
    """Robust pose from ≥ 4 points: minimal 3-ray samples (every real solution scored by the
    other points' ray–point distances, ``threshold`` in target units), then the linear
    pose and the ray–point refinement on the inliers. Returns (R, t, inliers (N,) bool).
    """
    o_all = np.asarray(origins, float).reshape(-1, 3)
    d_all = np.asarray(directions, float).reshape(-1, 3)
    Q_all = np.asarray(target_points, float).reshape(-1, 3)
    ok = np.isfinite(o_all).all(1) & np.isfinite(d_all).all(1) & np.isfinite(Q_all).all(1)
    o, d, Q = o_all[ok], d_all[ok] / np.linalg.norm(d_all[ok], axis=1, keepdims=True), Q_all[ok]
    if len(Q) < 4:
        raise SfmError(f"3-ray pose: {len(Q)} points with rays, at least 4 needed")

    def fit(idx):
        if len(idx) == 3:
            return pose_p3r(o[idx], d[idx], Q[idx])
        R, t = _best_minimal(o[idx], d[idx], Q[idx])
        return [refine_pose_rays(R, t, o[idx], d[idx], Q[idx])[:2]]

    def residuals(model):
        return np.linalg.norm(ray_point_residuals(*model, o, d, Q), axis=1)

    (R, t), inl = ransac(len(Q), 3, fit, residuals, threshold, seed=seed, max_iters=max_iters,
                         confidence=confidence)
    inliers = np.zeros(len(o_all), bool)
    inliers[np.flatnonzero(ok)[inl]] = True
    return R, t, inliers


def _best_minimal(o, d, Q):
    """The 3-ray pose, on three well-spread points of Q, that best fits all the rays."""
    i = int(np.argmax(np.linalg.norm(Q - Q.mean(0), axis=1)))
    j = int(np.argmax(np.linalg.norm(Q - Q[i], axis=1)))
    u = (Q[j] - Q[i]) / np.linalg.norm(Q[j] - Q[i])
    w = Q - Q[i]
    k = int(np.argmax(np.linalg.norm(w - (w @ u)[:, None] * u, axis=1)))
    poses = pose_p3r(o[[i, j, k]], d[[i, j, k]], Q[[i, j, k]])
    if not poses:
        raise SfmError("3-ray pose: no real solution")
    cost = [np.sum(ray_point_residuals(R, t, o, d, Q) ** 2) for R, t in poses]
    return poses[int(np.argmin(cost))]
