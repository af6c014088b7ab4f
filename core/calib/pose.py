"""Pose of a known object against calibrated rays (docs/algorithms.md §7.3; chaining: §5.2).

A target point X = R Q + t must lie on its pixel's ray (A, B):
[B]× (R Q + t) = [B]× A — linear in (R, t): 9 unknowns (r1, r2, t) for a
planar target (≥ 5 points), 12 for a 3D one (≥ 6 points).

* Non-central (and axial) rays: the system is inhomogeneous and gives the metric
  pose directly.
* Central rays (all A = O): it is homogeneous in (r1, r2, t - O) — solving it as
  inhomogeneous would be meaningless. The SVD null vector is scaled so that
  ‖r1‖ = ‖r2‖ = 1 on average and its sign chosen so that the points lie on the
  positive half-rays, B·(X - O) > 0 (≥ 4 points planar, ≥ 6 for 3D).
* Nearly central rays make the inhomogeneous system ill-conditioned; the central
  variant with the fitted centre is then tried too, and the better refined pose kept.

The linear pose is orthonormalised and refined by the ray–point cost
Σ ‖(I - B Bᵀ)(R Q + t - A)‖² (scipy least_squares).

Robustness policies of :func:`pose_grid` / :func:`pose_from_model` (``POLICIES``):
"plain" — the linear pose refined by the ray–point cost; "ransac" — LO-RANSAC over
minimal samples (inlier ray–point distance ``threshold``, target units), refined on
the inliers; "cauchy" — a few poor rays must not tilt or flip the pose: with
``threshold``, LO-RANSAC, then a Cauchy-loss refinement on every point at that scale;
without (or with no consensus), three Cauchy rounds at twice the robust spread of the
distances. A pose from a frozen model (pixels → the model's rays) may then be refined
by reprojection (:func:`refine_pose_pixels`), the model fixed.

Synopsis::

    R, t = pose_from_rays(origins, directions, target_points, kind="central")
    R, t, inliers = pose_from_rays_ransac(o, d, Q, kind="noncentral", threshold=0.5, seed=0)
    R, t = pose_grid(o, d, Q, "axial", policy="ransac", threshold=0.5)
    R, t = pose_from_model(model, pixels, Q, policy="cauchy", reproject=True)
"""
from __future__ import annotations

import numpy as np

from core.calib.degeneracy import DegenerateConfiguration, null_space_svd, numerical_nullity
from core.calib.errors import CalibrationError
from core.calib.linear_base import pose_from_rt, project_so3
from core.calib.ransac import ransac
from core.calib.rays import closest_point_to_lines
from core.errors import RaycalError
from core.geometry import mad_sigma, pose_vectors, poses_from_vectors, rodrigues, skew

COND_NEARLY_CENTRAL = 1e7
POLICIES = ("plain", "ransac", "cauchy")
#: Residual (px) given to an observation whose point the current model cannot image.
INVISIBLE_PX = 1e3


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
        return pose_from_rt(P)
    M = np.column_stack([x[0:3], x[3:6], x[6:9]])
    return project_so3(M), x[9:12].copy()


def _linear_noncentral(o, d, Q, planar):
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


def _linear_central(O, d, Q, planar):
    """Pose from the homogeneous system, the points in units of :func:`_rms_radius` (its
    columns mix Q with 1: unscaled, the null vector would depend on the length unit)."""
    size = _rms_radius(Q)
    Q = Q / size
    A = _design(Q, d, planar)
    s, Vt = null_space_svd(A)
    if numerical_nullity(s)[0] > 1:
        raise DegenerateConfiguration("central pose: the homogeneous system has nullity > 1 "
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
        raise DegenerateConfiguration(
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
        raise DegenerateConfiguration("pose_from_rays: origins, directions and target points "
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
    Returns (R (3,3), t (3,)). Raises DegenerateConfiguration for too few points
    (central: 4 planar / 6 3D; otherwise 5 planar / 6 3D) or a singular system.
    """
    o, d, Q, planar = _prepare(origins, directions, target_points, planar)
    central = kind == "central"
    need = (4 if planar else 6) if central else (5 if planar else 6)
    if len(Q) < need:
        raise DegenerateConfiguration(f"pose estimation: {len(Q)} points with rays, at least "
                                      f"{need} needed")
    Q0 = Q.mean(0)
    Qc = Q - Q0 if not planar else Q - np.array([Q0[0], Q0[1], 0.0])
    shift = Q - Qc                                   # target-frame shift (conditioning)
    cands = []
    if central:
        O = o.mean(0)
        cands.append(_linear_central(O, d, Qc, planar))
    else:
        R, t, cond = _linear_noncentral(o, d, Qc, planar)
        cands.append((R, t))
        if cond > COND_NEARLY_CENTRAL:
            O = closest_point_to_lines(o, d)
            if np.all(np.isfinite(O)):
                cands.append(_linear_central(O, d, Qc, planar))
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
    Raises DegenerateConfiguration when no sample gives enough inliers.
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

    model, inl = ransac(len(Q), m, fit, residuals, threshold, seed=seed, max_iters=max_iters,
                        confidence=confidence)
    inliers = np.zeros(len(o_all), bool)
    inliers[np.flatnonzero(ok)[inl]] = True
    return model[0], model[1], inliers


# --- one grid against rays, with a robustness policy ---------------------------------------
def pose_grid(origins, directions, points, kind: str, *, policy: str = "plain",
              threshold: float | None = None):
    """Pose (R (3,3), t (3,)) of one grid against known rays, by a robustness ``policy``
    of ``POLICIES`` (module docstring); origins, directions, points (N, 3) as in
    :func:`pose_from_rays`; threshold: ray–point inlier distance (target units),
    required by "ransac". Raises DegenerateConfiguration when the pose cannot be found."""
    if policy == "plain":
        return pose_from_rays(origins, directions, points, kind)
    if policy == "ransac":
        R, t, inl = pose_from_rays_ransac(origins, directions, points, kind, threshold=threshold)
        R, t, _ = refine_pose_rays(R, t, origins[inl], directions[inl], points[inl])
        return R, t
    if policy != "cauchy":
        raise ValueError(f"unknown pose policy {policy!r}; use one of {', '.join(POLICIES)}")
    o, d, X = origins, directions, points
    if threshold is not None and threshold > 0:
        try:
            R, t, _ = pose_from_rays_ransac(o, d, X, kind=kind, threshold=threshold)
            return refine_pose_rays(R, t, o, d, X, loss="cauchy", f_scale=threshold)[:2]
        except RaycalError:
            pass                       # no consensus: the plain robust refinement below
    R, t = pose_from_rays(o, d, X, kind=kind)  # ray–point refined
    size = float(np.ptp(X, axis=0).max()) or 1.0
    for _ in range(3):                 # the spread shrinks as the pose leaves the bad rays
        spread = mad_sigma(np.linalg.norm(ray_point_residuals(R, t, o, d, X), axis=1))
        if spread <= 1e-12 * size:     # exact data
            break
        R, t, _ = refine_pose_rays(R, t, o, d, X, loss="cauchy", f_scale=2.0 * spread)
    return R, t


# --- one image against a frozen model -------------------------------------------------------
def pose_from_model(model, pixels: np.ndarray, points: np.ndarray, *, policy: str = "plain",
                    threshold: float | None = None, min_points: int = 6,
                    reproject: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Pose (R (3,3), t (3,)) of one image's target seen by a frozen model.

    pixels (N, 2) px, points (N, 3) target coordinates; the pixels are unprojected to
    the model's rays and the grid posed on them by :func:`pose_grid` (``policy``,
    ``threshold``) with the model's kind; reproject: then refine by reprojection
    (:func:`refine_pose_pixels`). Raises CalibrationError when fewer than
    ``min_points`` of the pixels have rays.
    """
    o, d = model.unproject(pixels)
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    if ok.sum() < min_points:
        raise CalibrationError("too few of the image's points lie where the model has rays")
    R, t = pose_grid(o[ok], d[ok], points[ok], model.kind, policy=policy, threshold=threshold)
    if reproject:
        R, t = refine_pose_pixels(model, pixels, points, R, t)
    return R, t


def refine_pose_pixels(model, pixels, points, R, t):
    """Reprojection-error refinement of one pose (R (3,3), t (3,)) with the model fixed
    (Levenberg–Marquardt on the pose vector); an unimageable point's residual is
    ``INVISIBLE_PX``. Returns (R, t)."""
    from scipy.optimize import least_squares

    def res(v):
        Rk, tk = poses_from_vectors(v)
        q = model.project(points @ Rk[0].T + tk[0])
        r = q - pixels
        r[~np.isfinite(r)] = INVISIBLE_PX
        return r.ravel()

    sol = least_squares(res, pose_vectors(R[None], t[None]).ravel(), method="lm")
    Rk, tk = poses_from_vectors(sol.x)
    return Rk[0], tk[0]
