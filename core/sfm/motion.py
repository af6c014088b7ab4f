"""Relative motion of two calibrated cameras from matched rays (spec §7.1).

    m = relative_motion(o1, d1, o2, d2)            # rays (N, 3) in each camera's model frame
    m.R, m.t                                       # X1 = R X2 + t; |t| metric iff m.scale_known
    m.nullity, m.method, m.inliers, m.warnings

Rays L = (d; m), m = o × d, meet iff d1ᵀ E d2 + d1ᵀ R m2 + m1ᵀ R d2 = 0, E = [t]× R.

* ``method="17"``: unknowns (E, R), 18, the R block shared — 17 rays; ``"26"``: the two R
  blocks separate, 27 unknowns — 26 rays, averaged. R = SO(3) projection of the block,
  λ = tr(Rᵀ(A + B)) / (‖A‖² + ‖B‖²), [t]× = skew(λ Ê Rᵀ).
* The nullity of the system (singular values ≤ ``NULL_TOL`` × the largest) is checked
  (spec's table): two central cameras → the 8-point essential matrix on ray directions,
  the decomposition (``cv2.decomposeEssentialMat``, valid for any unit directions) chosen
  by positive depth along both half-rays, t of unit length; otherwise, when the nullity
  exceeds 1 (or the null vector holds no rotation), R and the direction of t from the
  central approximation (each camera's point nearest to all its rays), then t linearly with
  its scale from the full constraint, d1ᵀ[t]×R d2 = −(d1ᵀ R m2 + m1ᵀ R d2), and (R, t)
  refined on the ray–ray residual.
* Everything runs inside RANSAC (:mod:`.ransac`): samples of 17 / 26 / 8 rays; the residual
  is angular: the distance between the two rays at their closest points divided by the
  mean depth of those points (rad; infinite behind either camera or for parallel rays).

Frames are conditioned first: each camera's origin moved to its rays' nearest point and
both scaled by one common factor; the motion is mapped back.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from core.geometry import skew

from .errors import SfmError
from .ransac import ransac
from .triangulate import midpoint

NULL_TOL = 1e-8             # singular value / largest one below which a direction is null
CENTRAL_TOL = 1e-9          # ray–centre distance / scale below which a camera is central
MAD_SIGMA = 1.4826          # σ of a Gaussian / its median absolute deviation
DEFAULT_THRESHOLD = 0.05    # first-pass inlier bound (rad) when none is given
PURE_ROTATION = 0.9         # share of inliers that a pure rotation explains → degenerate


@dataclass(frozen=True)
class RelativeMotion:
    """Pose of camera 2 in camera 1: X1 = R X2 + t (R (3, 3), t (3,)); scale_known: |t| is
    metric (else unit); nullity of the 17-point system on the inliers; method: "17", "26",
    "essential" (both central) or "central-approx" (fallback); inliers (N,) bool."""

    R: np.ndarray
    t: np.ndarray
    scale_known: bool
    nullity: int
    method: str
    inliers: np.ndarray
    warnings: tuple[str, ...] = ()


# --- the linear systems ---------------------------------------------------------------------
def plucker(o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (N, 3) and moments o × d (N, 3)."""
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return d, np.cross(o, d)


def generalized_system(o1, d1, o2, d2, method: str = "17") -> np.ndarray:
    """Rows (N, 18) over [vec E, vec R] ("17") or (N, 27) over [vec E, vec A, vec B]
    ("26", d1ᵀ A m2 + m1ᵀ B d2) of the generalised epipolar constraint (row-major vec)."""
    a1, m1 = plucker(o1, d1)
    a2, m2 = plucker(o2, d2)
    outer = lambda x, y: (x[:, :, None] * y[:, None, :]).reshape(len(x), 9)  # noqa: E731
    if method == "17":
        return np.hstack([outer(a1, a2), outer(a1, m2) + outer(m1, a2)])
    if method == "26":
        return np.hstack([outer(a1, a2), outer(a1, m2), outer(m1, a2)])
    raise SfmError(f"unknown motion method {method!r}; use '17' or '26'")


def nullity(A: np.ndarray, tol: float = NULL_TOL) -> tuple[int, np.ndarray, np.ndarray]:
    """(null-space dimension, singular values (n,) descending, padded with zeros; Vt (n, n))."""
    n = A.shape[1]
    _, s, Vt = np.linalg.svd(A, full_matrices=True)
    s = np.concatenate([s, np.zeros(n - s.size)])
    return int(np.sum(s <= tol * max(s[0], 1e-300))), s, Vt


def _so3(M: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(M)
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def extract(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(R, t, rotation quality) from a null vector (18,) or (27,): quality = smallest /
    largest singular value of the averaged R block (1 for an exact rotation)."""
    E = x[:9].reshape(3, 3)
    blocks = [x[9:18].reshape(3, 3)] if x.size == 18 else [x[9:18].reshape(3, 3),
                                                           x[18:27].reshape(3, 3)]
    Rb = sum(blocks) / len(blocks)
    if np.linalg.det(Rb) < 0:
        E, Rb, blocks = -E, -Rb, [-b for b in blocks]
    R = _so3(Rb)
    lam = np.trace(R.T @ sum(blocks)) / sum(np.sum(b * b) for b in blocks)
    S = lam * E @ R.T
    t = 0.5 * np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]])
    sv = np.linalg.svd(Rb, compute_uv=False)
    return R, t, float(sv[-1] / max(sv[0], 1e-300))


# --- residuals --------------------------------------------------------------------------------
def _closest(R, t, o1, d1, o2, d2):
    """Camera 2's rays in frame 1 and the depths (l1, l2) of the two rays' closest points."""
    O2, D2 = o2 @ R.T + t, d2 @ R.T
    w = O2 - o1
    c = np.einsum("ij,ij->i", d1, D2)
    den = 1.0 - c * c
    a, b = np.einsum("ij,ij->i", w, d1), np.einsum("ij,ij->i", w, D2)
    with np.errstate(divide="ignore", invalid="ignore"):
        return O2, D2, den, (a - c * b) / den, (c * a - b) / den


def angular_residuals(R, t, o1, d1, o2, d2) -> np.ndarray:
    """(N,) ray–ray distance at the closest points / their mean depth (rad); inf behind a
    camera or for parallel rays. Rays in their own frames, camera 2 mapped by (R, t)."""
    O2, D2, den, l1, l2 = _closest(R, t, o1, d1, o2, d2)
    with np.errstate(invalid="ignore"):
        gap = np.linalg.norm(o1 + l1[:, None] * d1 - O2 - l2[:, None] * D2, axis=1)
        ok = (den > 1e-12) & (l1 > 0) & (l2 > 0)
    return np.where(ok, gap / np.where(ok, 0.5 * (l1 + l2), 1.0), np.inf)


def _signed_residuals(R, t, o1, d1, o2, d2) -> np.ndarray:
    """(N,) signed ray–ray distance along d1 × R d2 over the mean depth (smooth)."""
    O2, D2, den, l1, l2 = _closest(R, t, o1, d1, o2, d2)
    n = np.cross(d1, D2)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    depth = np.nan_to_num(0.5 * (np.abs(l1) + np.abs(l2)), nan=1.0, posinf=1.0)
    return np.einsum("ij,ij->i", O2 - o1, n) / np.maximum(depth, 1e-9)


def refine(R, t, o1, d1, o2, d2):
    """(R, t) refined by least squares on the signed ray–ray residual (non-central pairs)."""
    def fun(v):
        return _signed_residuals(Rotation.from_rotvec(v[:3]).as_matrix() @ R, t + v[3:],
                                 o1, d1, o2, d2)
    sol = least_squares(fun, np.zeros(6), x_scale="jac", xtol=1e-14, ftol=1e-14, gtol=1e-14)
    return Rotation.from_rotvec(sol.x[:3]).as_matrix() @ R, t + sol.x[3:]


# --- solvers (conditioned frames) --------------------------------------------------------------
def _linear(A: np.ndarray):
    """[(R, t)] from the null vector of rows A; SfmError when it holds no rotation."""
    _, _, Vt = nullity(A)
    R, t, quality = extract(Vt[-1])
    if quality < 0.5:
        raise SfmError("the null vector of the generalised system holds no rotation")
    return [(R, t)]


def _essential(o1, d1, o2, d2):
    """[(R, t)] of the 8-point essential matrix on directions, |t| = 1, the decomposition
    with the most rays of positive depth on both half-rays (origins at the centres)."""
    M = (d1[:, :, None] * d2[:, None, :]).reshape(len(d1), 9)
    E = np.linalg.svd(M)[2][-1].reshape(3, 3)
    Ra, Rb, tc = cv2.decomposeEssentialMat(E)
    cands = [(Rk, s * tc.ravel()) for Rk in (Ra, Rb) for s in (1.0, -1.0)]
    front = [np.isfinite(angular_residuals(Rk, tk, o1, d1, o2, d2)).sum() for Rk, tk in cands]
    return [cands[int(np.argmax(front))]]


def translation_with_scale(R, o1, d1, o2, d2) -> np.ndarray:
    """t (3,) for fixed R from d1ᵀ[t]×R d2 = −(d1ᵀ R m2 + m1ᵀ R d2) (linear least squares)."""
    a1, m1 = plucker(o1, d1)
    a2, m2 = plucker(o2, d2)
    v = a2 @ R.T
    A = np.cross(v, a1)
    b = -(np.einsum("ij,ij->i", a1, m2 @ R.T) + np.einsum("ij,ij->i", m1, v))
    s = np.linalg.svd(A, compute_uv=False)
    if s[-1] <= 1e-9 * s[0]:
        raise SfmError("the translation's scale is not determined by these rays")
    return np.linalg.lstsq(A, b, rcond=None)[0]


def _central_approx(o1, d1, o2, d2):
    """[(R, t)]: R from the essential matrix of the directions (each camera taken as central
    at its conditioned origin), t linearly with scale, both refined on the ray–ray residual."""
    (R, _), = _essential(np.zeros_like(o1), d1, np.zeros_like(o2), d2)
    t = translation_with_scale(R, o1, d1, o2, d2)
    return [refine(R, t, o1, d1, o2, d2)]


# --- conditioning and the decision ------------------------------------------------------------
def _rows(o1, d1, o2, d2):
    arrs = [np.asarray(a, float) for a in (o1, d1, o2, d2)]
    if any(a.ndim != 2 or a.shape[1] != 3 for a in arrs) or len({len(a) for a in arrs}) != 1:
        raise SfmError("relative_motion: o1, d1, o2, d2 must all be (N, 3) with the same N")
    ok = np.all([np.isfinite(a).all(1) for a in arrs], axis=0)
    ok &= (np.linalg.norm(arrs[1], axis=1) > 0) & (np.linalg.norm(arrs[3], axis=1) > 0)
    out = [a[ok] for a in arrs]
    out[1] = out[1] / np.linalg.norm(out[1], axis=1, keepdims=True)
    out[3] = out[3] / np.linalg.norm(out[3], axis=1, keepdims=True)
    return ok, out


def _centre(o, d, central):
    """(point nearest to all rays (3,), RMS ray distance from it, central?)."""
    c = midpoint(o[None], d[None])[0]
    if not np.isfinite(c).all():
        c = o.mean(0)
    w = o - c
    dist = np.linalg.norm(w - np.einsum("ij,ij->i", w, d)[:, None] * d, axis=1)
    spread = float(np.sqrt(np.mean(dist ** 2)))
    if central is None:
        central = bool(dist.max() <= CENTRAL_TOL * (1.0 + np.abs(o).max()))
    return c, (0.0 if central else spread), bool(central)


def _choose(A, both_central: bool, method: str):
    """(solver name, structural null count) from the full system's singular values."""
    k, _, Vt = nullity(A)
    if both_central:
        return "essential", k
    if k >= 2:
        return "central-approx", k
    if k == 1 and extract(Vt[-1])[2] < 0.5:           # an exact null vector, not a motion
        return "central-approx", k
    return method, k


def relative_motion(o1, d1, o2, d2, *, central=(None, None), ransac=True, threshold=None,
                    seed=0, method: str = "17", max_iters: int = 2000) -> RelativeMotion:
    """Pose (R, t) of camera 2 in camera 1 (X1 = R X2 + t) from matched rays (module docstring).

    o1, d1, o2, d2: (N, 3) rays of the N matches in each camera's model frame (rows with
    NaN are ignored); central: per camera True / False / None = detect from the rays;
    ransac: robust estimation (else all rows are inliers); threshold: inlier bound on the
    angular residual (rad), None = a first pass at 0.05 rad then 3 robust σ of its inliers;
    method: "17" or "26". Raises SfmError on too few rays, a pure rotation between central
    cameras, or an undetermined translation.
    """
    valid, (o1, d1, o2, d2) = _rows(o1, d1, o2, d2)
    if len(o1) < 8:
        raise SfmError(f"relative motion: {len(o1)} matched rays, at least 8 needed")
    c1, s1, cen1 = _centre(o1, d1, central[0])
    c2, s2, cen2 = _centre(o2, d2, central[1])
    scale = float(np.hypot(s1, s2)) or 1.0
    p1, p2 = (o1 - c1) / scale, (o2 - c2) / scale
    if cen1:
        p1 = np.zeros_like(p1)
    if cen2:
        p2 = np.zeros_like(p2)
    A = generalized_system(p1, d1, p2, d2, method)
    name, k = _choose(generalized_system(p1, d1, p2, d2, "17"), cen1 and cen2, method)
    size = {"17": 17, "26": 26}.get(name, 8)
    if len(o1) < size:
        raise SfmError(f"relative motion ({name}): {len(o1)} matched rays, at least {size} needed")
    fit = {"essential": lambda i: _essential(p1[i], d1[i], p2[i], d2[i]),
           "central-approx": lambda i: _central_approx(p1[i], d1[i], p2[i], d2[i])
           }.get(name, lambda i: _linear(A[i]))
    res = lambda m: angular_residuals(*m, p1, d1, p2, d2)     # noqa: E731
    (R, t), inl = _robust(len(p1), size, fit, res, threshold, seed, max_iters, ransac)
    if name != "essential":
        R, t = refine(R, t, p1[inl], d1[inl], p2[inl], d2[inl])
    warns = _warnings(name, k, R, t, p1, d1, p2, d2, inl, cen1 and cen2)
    exact = bool(np.median(res((R, t))[inl]) <= 1e-8)
    base = scale * t if name != "essential" else t / np.linalg.norm(t)
    inliers = np.zeros(len(valid), bool)
    inliers[np.flatnonzero(valid)[inl]] = True
    # noise lifts the solution's own null direction: count it back
    null = k if exact else k + 1
    return RelativeMotion(R, c1 - R @ c2 + base, not (cen1 and cen2), null, name, inliers,
                          warns)


def _robust(n, size, fit, res, threshold, seed, max_iters, robust):
    """((R, t), inliers (n,) bool): RANSAC (module docstring) or one fit on every row."""
    if not robust:
        return fit(np.arange(n))[0], np.ones(n, bool)
    th = DEFAULT_THRESHOLD if threshold is None else float(threshold)
    if not (np.isfinite(th) and th > 0):
        raise SfmError(f"relative motion: the threshold must be > 0 rad, got {threshold}")
    model, inl = ransac(n, size, fit, res, th, seed=seed, max_iters=max_iters)
    if threshold is None:                       # adapt the bound to the inliers' spread
        r = res(model)
        th = float(np.clip(3 * MAD_SIGMA * np.median(r[inl]), 1e-6, DEFAULT_THRESHOLD))
        inl = r < th
        if inl.sum() > size:
            model = fit(np.flatnonzero(inl))[0]
            inl = res(model) < th
    return model, inl


def _warnings(name, k, R, t, p1, d1, p2, d2, inl, both_central) -> tuple[str, ...]:
    """Degeneracy report; SfmError for a pure rotation between central cameras."""
    out = []
    if name == "central-approx":
        out.append(f"the 17-point system has {k} null directions beyond the motion's: R from "
                   "the central approximation, t linear with scale, refined")
    if both_central:
        out.append("both cameras central: the translation's scale is unknown (|baseline| = 1)")
        U, _, Vt = np.linalg.svd(d1[inl].T @ d2[inl])
        Rr = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
        ang = np.linalg.norm(d1[inl] - d2[inl] @ Rr.T, axis=1)
        r = angular_residuals(R, t, p1[inl], d1[inl], p2[inl], d2[inl])
        if np.mean(ang <= 3 * np.maximum(np.median(r[np.isfinite(r)]), 1e-9)) >= PURE_ROTATION:
            raise SfmError("relative motion: the rays fit a pure rotation; the translation "
                           "between the central cameras is not determined")
    if inl.mean() < 0.5:
        out.append(f"only {inl.sum()} of {len(inl)} matches are inliers")
    return tuple(out)
