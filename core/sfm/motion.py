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
  Under RANSAC the central approximation is tried too (noise can swamp the 17-point
  solver) and the larger consensus at the smaller of their inlier bounds kept; when no
  consensus forms for non-central cameras (nearly central ones under noise), they are
  solved as central (the direction of t only), with a warning.
* Everything runs inside LO-RANSAC (:mod:`.ransac`): samples of 17 / 26 / 8 rays, local
  optimisation by the refinement; the residual is angular: the distance
  between the two rays at their closest points divided by the mean depth of those points
  (rad; infinite behind either camera or for parallel rays). Without a threshold: 0.02
  rad, widened to 0.05 and 0.125 while no consensus forms, then 3 robust σ of the
  inliers' residuals.
* Warnings: the fallback taken, an unknown scale (two central cameras), a poorly
  determined scale (relative standard error of |t| from the refinement's Jacobian above
  ``SCALE_WARN``), few inliers. Errors (SfmError): fewer than 8 rays, a pure rotation
  between central cameras, no consensus.

Frames are conditioned first: each camera's origin moved to its rays' nearest point and
both scaled by one common factor; the motion is mapped back.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from core.geometry import frame_of, rodrigues

from .errors import SfmError
from .ransac import ransac
from .triangulate import midpoint

NULL_TOL = 1e-8             # singular value / largest one below which a direction is null
CENTRAL_TOL = 1e-9          # ray–centre distance / scale below which a camera is central
MAD_SIGMA = 1.4826          # σ of a Gaussian / its median absolute deviation
DEFAULT_THRESHOLD = 0.02    # first-pass inlier bound (rad) when none is given ...
WIDENED = (DEFAULT_THRESHOLD, 0.05, 0.125)  # ... widened while no consensus forms
SCALE_WARN = 0.1            # relative standard error of |t| above which a warning is given
PURE_ROTATION = 0.9         # share of inliers that a pure rotation explains → degenerate
SAMPLE_NFEV = 10            # refinement evaluations of a minimal central-approximation sample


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
    _, s, Vt = np.linalg.svd(A, full_matrices=A.shape[0] < n)   # Vt (n, n); no (N, N) U
    s = np.concatenate([s, np.zeros(n - s.size)])
    return int(np.sum(s <= tol * max(s[0], 1e-300))), s, Vt


def project_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation (3, 3) to a 3×3 matrix (SVD, det +1)."""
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
    R = project_so3(Rb)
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


def _signed_batch(Rs, ts, o1, d1, o2, d2) -> np.ndarray:
    """(K, N) signed ray–ray distances along d1 × R d2 over the mean depth, for K poses
    Rs (K, 3, 3), ts (K, 3) at once (smooth in the pose)."""
    O2 = np.einsum("kij,nj->kni", Rs, o2) + ts[:, None]
    D2 = np.einsum("kij,nj->kni", Rs, d2)
    w = O2 - o1
    c = np.einsum("nj,knj->kn", d1, D2)
    a, b = np.einsum("knj,nj->kn", w, d1), np.einsum("knj,knj->kn", w, D2)
    den = np.maximum(1.0 - c * c, 1e-12)
    depth = 0.5 * (np.abs(a - c * b) + np.abs(c * a - b)) / den
    n = np.cross(d1, D2)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return np.einsum("knj,knj->kn", w, n) / np.maximum(depth, 1e-9)


_STEP = 1e-7 * np.vstack([np.zeros(6), np.eye(6)])      # forward-difference increments


def _increments(R, t, V, o1, d1, o2, d2) -> np.ndarray:
    """(K, N) signed residuals at the poses (rodrigues(V[:, :3]) R, t + V[:, 3:])."""
    return _signed_batch(rodrigues(V[:, :3]) @ R, t + V[:, 3:], o1, d1, o2, d2)


def _jacobian(R, t, v, *rays) -> tuple[np.ndarray, np.ndarray]:
    """(residuals (N,), Jacobian (N, 6)) at increment v (6,) by batched forward differences."""
    r = _increments(R, t, v + _STEP, *rays)
    return r[0], ((r[1:] - r[0]) / _STEP[1, 0]).T


def refine(R, t, o1, d1, o2, d2, max_nfev: int = 50, tol: float = 1e-10,
           central: bool = False):
    """(R, t) refined by Levenberg–Marquardt on the signed ray–ray residual (increments: a
    rotation vector and a translation; Jacobian by batched forward differences). central:
    the cost does not depend on |t| (two central cameras), which is then held: t moves on
    its sphere (2 increments on the tangent plane), so the normal equations are not
    singular along |t| (where LM would crawl: 20–27 Jacobians per call, 4–6 held)."""
    from scipy.optimize import leastsq      # loads slowly: only when refining; MINPACK's LM
                                            # without least_squares' wrapping (~1.5 ms a call)
    rays = (o1, d1, o2, d2)
    if central:
        s = float(np.linalg.norm(t))
        u0 = t / s
        P = frame_of(u0[None])[0][:, :2]

        def pose(V):
            q = u0 + V[:, 3:] @ P.T
            return rodrigues(V[:, :3]) @ R, s * q / np.linalg.norm(q, axis=1, keepdims=True)
    else:
        def pose(V):
            return rodrigues(V[:, :3]) @ R, t + V[:, 3:]
    n = 5 if central else 6
    step = 1e-7 * np.vstack([np.zeros(n), np.eye(n)])

    def jac(v):
        r = _signed_batch(*pose(v + step), *rays)
        return ((r[1:] - r[0]) / step[1, 0]).T
    x = leastsq(lambda v: _signed_batch(*pose(v[None]), *rays)[0], np.zeros(n), Dfun=jac,
                xtol=tol, ftol=tol, gtol=tol, maxfev=max_nfev, full_output=True)[0]
    Rn, tn = pose(x[None])
    return Rn[0], tn[0]


def scale_uncertainty(R, t, o1, d1, o2, d2) -> float:
    """Relative standard error of |t| at (R, t): σ² (JᵀJ)⁻¹ of the ray–ray residuals, σ² their
    variance; large when the cost hardly depends on the scale (nearly central cameras)."""
    r, J = _jacobian(R, t, np.zeros(6), o1, d1, o2, d2)
    var = float(r @ r) / max(len(r) - 6, 1)
    try:
        C = var * np.linalg.inv(J.T @ J)
    except np.linalg.LinAlgError:
        return np.inf
    u = t / max(np.linalg.norm(t), 1e-300)
    return float(np.sqrt(max(u @ C[3:, 3:] @ u, 0.0)) / max(np.linalg.norm(t), 1e-300))


# --- solvers (conditioned frames) --------------------------------------------------------------
def _linear(A: np.ndarray, *rays):
    """[(R, t)] from the null vector of rows A, refined on ``rays`` (o1, d1, o2, d2) if
    given; SfmError when the null vector holds no rotation."""
    _, _, Vt = nullity(A)
    R, t, quality = extract(Vt[-1])
    if quality < 0.5:
        raise SfmError("the null vector of the generalised system holds no rotation")
    return [refine(R, t, *rays) if rays else (R, t)]


def _in_front(R, t, o1, d1, o2, d2):
    """(R, t) of a central pair (origins at the centres), |t| = 1, its sign the one with more
    rays of positive depth on both half-rays: the ray–ray residual is blind to it."""
    t = t / np.linalg.norm(t)
    front = [np.isfinite(angular_residuals(R, s * t, o1, d1, o2, d2)).sum() for s in (1, -1)]
    return R, (t if front[0] >= front[1] else -t)


def _essential(o1, d1, o2, d2, refined: bool = False):
    """[(R, t)] of the 8-point essential matrix on directions, |t| = 1, the decomposition
    with the most rays of positive depth on both half-rays (origins at the centres);
    refined: then refined on the ray–ray residual, the sign of t chosen again."""
    M = (d1[:, :, None] * d2[:, None, :]).reshape(len(d1), 9)
    E = np.linalg.svd(M)[2][-1].reshape(3, 3)
    Ra, Rb, tc = cv2.decomposeEssentialMat(E)
    cands = [(Rk, s * tc.ravel()) for Rk in (Ra, Rb) for s in (1.0, -1.0)]
    front = [np.isfinite(angular_residuals(Rk, tk, o1, d1, o2, d2)).sum() for Rk, tk in cands]
    R, t = cands[int(np.argmax(front))]
    if refined:
        R, t = _in_front(*refine(R, t, o1, d1, o2, d2, central=True), o1, d1, o2, d2)
    return [(R, t / np.linalg.norm(t))]


def _t_system(R, o1, d1, o2, d2):
    """Rows A (N, 3), b (N,) of A t = b: d1ᵀ[t]×R d2 = −(d1ᵀ R m2 + m1ᵀ R d2)."""
    a1, m1 = plucker(o1, d1)
    a2, m2 = plucker(o2, d2)
    v = a2 @ R.T
    return np.cross(v, a1), -(np.einsum("ij,ij->i", a1, m2 @ R.T) + np.einsum("ij,ij->i", m1, v))


def translation_with_scale(R, o1, d1, o2, d2) -> np.ndarray:
    """t (3,) for fixed R from d1ᵀ[t]×R d2 = −(d1ᵀ R m2 + m1ᵀ R d2) (linear least squares)."""
    A, b = _t_system(R, o1, d1, o2, d2)
    s = np.linalg.svd(A, compute_uv=False)
    if s[-1] <= 1e-9 * s[0]:
        raise SfmError("the translation's scale is not determined by these rays")
    return np.linalg.lstsq(A, b, rcond=None)[0]


def _central_approx(o1, d1, o2, d2):
    """[(R, t)]: R from the essential matrix of the directions (each camera taken as central
    at its conditioned origin), t linearly with scale from the full constraint, both
    refined on the ray–ray residual — a minimal sample too (``SAMPLE_NFEV`` evaluations):
    the central approximation errs by about the camera's size over the depth (a rig's
    spacing: 0.1 rad), more than the inlier bound, and an unrefined sample's consensus
    would only form at a wide bound, where a wrong motion can win."""
    (R, _), = _essential(np.zeros_like(o1), d1, np.zeros_like(o2), d2)
    t = translation_with_scale(R, o1, d1, o2, d2)
    return [refine(R, t, o1, d1, o2, d2, max_nfev=50 if len(o1) > 8 else SAMPLE_NFEV)]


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
    """(point nearest to all rays (3,), RMS distance of the origins from it (0 if central),
    central?)."""
    c = midpoint(o[None], d[None])[0]
    if not np.isfinite(c).all():
        c = o.mean(0)
    w = o - c
    dist = np.linalg.norm(w - np.einsum("ij,ij->i", w, d)[:, None] * d, axis=1)
    if central is None:
        central = bool(dist.max() <= CENTRAL_TOL * (1.0 + np.abs(o).max()))
    return c, (0.0 if central else float(np.sqrt(np.mean(np.sum(w ** 2, 1))))), bool(central)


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
                    seed=0, method: str = "17", max_iters: int = 1000) -> RelativeMotion:
    """Pose (R, t) of camera 2 in camera 1 (X1 = R X2 + t) from matched rays (module docstring).

    o1, d1, o2, d2: (N, 3) rays of the N matches in each camera's model frame (rows with
    NaN are ignored); central: per camera True / False / None = detect from the rays;
    ransac: robust estimation (else all rows are inliers); threshold: inlier bound on the
    angular residual (rad), None = a first pass at 0.02 rad (0.05,
    then 0.125 while no consensus forms), then 3 robust σ of the inliers' residuals over
    three refits;
    method: "17" or "26". Raises SfmError on too few rays, a pure rotation between central
    cameras, or an undetermined translation.
    """
    valid, rays = _rows(o1, d1, o2, d2)
    if len(rays[0]) < 8:
        raise SfmError(f"relative motion: {len(rays[0])} matched rays, at least 8 needed")
    opts = dict(ransac=ransac, threshold=threshold, seed=seed, method=method,
                max_iters=max_iters)
    try:
        m = _motion(*rays, central, **opts)
    except SfmError as e:
        if tuple(central) == (True, True) or not ransac:
            raise
        try:
            m = _motion(*rays, (True, True), **opts)        # the last resort: as central
        except SfmError:
            raise e from None
        m = replace(m, warnings=m.warnings + (
            f"no consensus as non-central cameras ({e}); solved as central cameras: "
            "the direction of t only",))
    inliers = np.zeros(len(valid), bool)
    inliers[np.flatnonzero(valid)[m.inliers]] = True
    return replace(m, inliers=inliers)


def _motion(o1, d1, o2, d2, central, *, ransac, threshold, seed, method, max_iters):
    """:func:`relative_motion` on finite rows with unit directions (inliers over them)."""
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
    if name == "essential":
        _check_rotation(d1, d2, DEFAULT_THRESHOLD if threshold is None else float(threshold))
    if len(o1) < size:
        raise SfmError(f"relative motion ({name}): {len(o1)} matched rays, at least {size} needed")
    fit = {"essential": lambda i: _essential(p1[i], d1[i], p2[i], d2[i], refined=len(i) > 8),
           "central-approx": lambda i: _central_approx(p1[i], d1[i], p2[i], d2[i])
           }.get(name, lambda i: _linear(A[i], *((p1[i], d1[i], p2[i], d2[i]) if len(i) > size
                                                  else ())))
    res = lambda m: angular_residuals(*m, p1, d1, p2, d2)     # noqa: E731

    def polish(m, i):
        rays = (p1[i], d1[i], p2[i], d2[i])
        R, t = refine(*m, *rays, central=name == "essential")
        return _in_front(R, t, *rays) if name == "essential" else (R, t)
    try:
        (R, t), inl, th = _robust(len(p1), size, fit, res, threshold, seed, max_iters, ransac,
                                  polish)
    except SfmError:
        if name not in ("17", "26"):
            raise
        inl, th = np.zeros(len(p1), bool), np.inf
    if name in ("17", "26") and ransac:     # noise may swamp the linear solver: compare
        fit = lambda i: _central_approx(p1[i], d1[i], p2[i], d2[i])      # noqa: E731
        try:
            (R2, t2), inl2, th2 = _robust(len(p1), 8, fit, res, threshold, seed, max_iters,
                                          ransac, polish)
        except SfmError:
            if not inl.any():
                raise
        else:
            common = min(th, th2)         # the consensus at one bound (each adapts its own)
            if not inl.any() or np.sum(res((R2, t2)) < common) > np.sum(res((R, t)) < common):
                (R, t), inl, th, name = (R2, t2), inl2, th2, "central-approx"
    (R, t), inl = _grow((R, t), inl, th, res, polish, widen=name != "essential")
    exact = bool(np.median(res((R, t))[inl]) <= 1e-8)
    base = scale * t if name != "essential" else t / np.linalg.norm(t)
    k = nullity(generalized_system(p1[inl], d1[inl], p2[inl], d2[inl], "17"))[0]
    null = k if exact else k + 1        # noise lifts the motion's own null direction
    warns = _warnings(name, null, R, t, p1, d1, p2, d2, inl, cen1 and cen2)
    return RelativeMotion(R, c1 - R @ c2 + base, not (cen1 and cen2), null, name, inl, warns)


def _robust(n, size, fit, res, threshold, seed, max_iters, robust, polish):
    """((R, t), inliers (n,) bool, final threshold): RANSAC (module docstring) or one fit on
    every row (threshold inf)."""
    if not robust:
        return fit(np.arange(n))[0], np.ones(n, bool), np.inf
    if threshold is not None and not (np.isfinite(threshold) and threshold > 0):
        raise SfmError(f"relative motion: the threshold must be > 0 rad, got {threshold}")
    for i, th in enumerate(WIDENED if threshold is None else (float(threshold),)):
        try:
            model, inl = ransac(n, size, fit, res, th, seed=seed, polish=polish,
                                max_iters=max_iters if i == 0 else max_iters // 10)
            break
        except SfmError:
            if threshold is not None or th == WIDENED[-1]:
                raise
    for _ in range(3):              # refit on the inliers; adapt the bound to their spread
        r = res(model)
        if threshold is None and inl.any():
            th = float(np.clip(3 * MAD_SIGMA * np.median(r[inl]), 1e-6, WIDENED[-1]))
        keep = r < th
        if keep.sum() <= size:
            break
        m2 = polish(model, np.flatnonzero(keep))
        inl2 = res(m2) < th
        if inl2.sum() < keep.sum():
            inl = keep
            break
        model, inl = m2, inl2
        if np.array_equal(inl2, keep):
            break
    if inl.sum() <= size:
        raise SfmError(f"relative motion: only {int(inl.sum())} inliers, more than {size} needed")
    return model, inl, th


def _grow(model, inl, th, res, polish, widen: bool = True):
    """(model, inliers) after a final polish on the inliers and, if that leaves rows within
    a wider bound unexplained (``widen``: a non-central camera), a polish on those: a
    consensus of one sub-camera only (a central pair, which any scale fits) grows there
    into the whole camera's."""
    model = polish(model, np.flatnonzero(inl))
    final = res(model) < th
    if final.sum() >= inl.sum():
        inl = final
    if not widen:
        return model, inl
    tried = inl
    r = res(model)
    for bound in (WIDENED[-1], 0.5, np.inf):
        wide = r < bound
        if wide.sum() <= inl.sum() or np.array_equal(wide, tried):     # nothing new to try
            continue
        tried = wide
        m2 = polish(model, np.flatnonzero(wide))
        inl2 = res(m2) < th
        if inl2.sum() > inl.sum():
            return m2, inl2
    return model, inl


def _check_rotation(d1, d2, threshold) -> None:
    """SfmError when ≥ ``PURE_ROTATION`` of the directions fit a pure rotation within half
    the threshold (rad): between central cameras the translation is then undetermined."""
    ang = np.linalg.norm(d1 - d2 @ project_so3(d1.T @ d2).T, axis=1)
    if np.mean(ang <= 0.5 * threshold) >= PURE_ROTATION:
        raise SfmError("relative motion: the rays fit a pure rotation; the translation "
                       "between the central cameras is not determined")


def _warnings(name, k, R, t, p1, d1, p2, d2, inl, both_central) -> tuple[str, ...]:
    """Degeneracy report (warning strings)."""
    out = []
    if name == "central-approx":
        out.append(f"the 17-point system has nullity {k} on these rays (or noise swamps it): "
                   "R from the central approximation, t linear with scale, refined")
    if not both_central:
        err = scale_uncertainty(R, t, p1[inl], d1[inl], p2[inl], d2[inl])
        if err > SCALE_WARN:
            out.append(f"the translation's scale is poorly determined (±{100 * err:.0f} %): "
                       "the cameras are nearly central for this scene")
    if both_central:
        out.append("both cameras central: the translation's scale is unknown (|baseline| = 1)")
    if inl.mean() < 0.5:
        out.append(f"only {inl.sum()} of {len(inl)} matches are inliers")
    return tuple(out)
