"""Pose of a known object against calibrated rays (docs/algorithms.md §7.3; chaining: §5.2).

The ray geometry is :mod:`core.sfm.pose` (one implementation, shared with structure from
motion); this module keeps the calibration's entry points and error type
(DegenerateConfiguration) and adds the robustness policies. A target point X = R Q + t
must lie on its pixel's ray (A, B):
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
by reprojection (:func:`refine_pose_pixels`), the model fixed — for a non-central or
axial model from its pose and from the central pose of the same rays, the one with the
lower reprojection error kept.

Synopsis::

    R, t = pose_from_rays(origins, directions, target_points, kind="central")
    R, t, inliers = pose_from_rays_ransac(o, d, Q, kind="noncentral", threshold=0.5, seed=0)
    R, t = pose_grid(o, d, Q, "axial", policy="ransac", threshold=0.5)
    R, t = pose_from_model(model, pixels, Q, policy="cauchy", reproject=True)
"""
from __future__ import annotations

import numpy as np

from core.calib.degeneracy import DegenerateConfiguration
from core.calib.errors import CalibrationError
from core.errors import RaycalError
from core.geometry import mad_sigma, pose_vectors, poses_from_vectors, skew
from core.sfm import pose as _sfm_pose
from core.sfm.errors import SfmError
from core.sfm.pose import ray_point_residuals, refine_pose_rays  # noqa: F401  (public here too)

POLICIES = ("plain", "ransac", "cauchy")
#: Residual (px) given to an observation whose point the current model cannot image.
INVISIBLE_PX = 1e3


def pose_from_rays(origins, directions, target_points, kind: str = "noncentral",
                   planar: bool | None = None, refine: bool = True):
    """:func:`core.sfm.pose.pose_from_rays` (the same arguments and result), raising
    DegenerateConfiguration for too few points or a singular system."""
    try:
        return _sfm_pose.pose_from_rays(origins, directions, target_points, kind, planar, refine)
    except SfmError as e:
        raise DegenerateConfiguration(str(e)) from None


def pose_from_rays_ransac(origins, directions, target_points, kind: str = "noncentral",
                          threshold: float = 1.0, seed: int = 0, planar: bool | None = None,
                          max_iters: int = 500, confidence: float = 0.999):
    """:func:`core.sfm.pose.pose_from_rays_ransac` (LO-RANSAC over minimal linear samples,
    ray–point scored; returns (R, t, inliers)), raising DegenerateConfiguration when no
    sample gives enough inliers."""
    try:
        return _sfm_pose.pose_from_rays_ransac(origins, directions, target_points, kind,
                                               threshold, seed, planar, max_iters, confidence)
    except SfmError as e:
        raise DegenerateConfiguration(str(e)) from None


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
    R, t = in_front(R, t, o[ok], d[ok], points[ok])
    if not reproject:
        return R, t
    starts = [(R, t)]
    if model.kind != "central":
        # rays that nearly meet at a point (a smooth line model near its central base):
        # the ray–point cost, in target units, favours a wrong pose nearer the rays'
        # origins, from which the reprojection refinement may not return; the central
        # pose of the same rays is a second start, the reprojection error decides
        try:
            starts.append(in_front(*pose_grid(o[ok], d[ok], points[ok], "central",
                                              policy=policy, threshold=threshold),
                                   o[ok], d[ok], points[ok]))
        except RaycalError:
            pass
    return min((refine_pose_pixels(model, pixels, points, *s) for s in starts),
               key=lambda p: pixel_cost(model, pixels, points, *p))


def pixel_cost(model, pixels, points, R, t) -> float:
    """Sum of squared reprojection errors (px²) of points (N, 3) at pose (R, t) against
    pixels (N, 2), an unimageable point at ``INVISIBLE_PX``."""
    r = model.project_observed(points @ R.T + t, pixels) - pixels
    return float(np.sum(np.where(np.isfinite(r), r, INVISIBLE_PX) ** 2))


def in_front(R, t, o, d, X):
    """The pose (R, t) of a planar target, or, when it puts most of the target behind its
    rays (a line fits a point on either side of its origin, so the axial and non-central
    linear poses may return the target reflected through the rays' origins), that
    reflection undone (R diag(−1, −1, 1), −t) and refined on the rays."""
    depth = np.einsum("ij,ij->i", X @ R.T + t - o, d)
    if not np.median(depth) < 0 or not np.allclose(X[:, 2], 0.0):
        return R, t
    return refine_pose_rays(R @ np.diag([-1.0, -1.0, 1.0]), -t, o, d, X)[:2]


def left_jacobian(w: np.ndarray) -> np.ndarray:
    """(K, 3, 3) left Jacobians of SO(3) at rotation vectors w (K, 3):
    d(R(w) X)/dw = −[R X]× J_l(w)."""
    w = np.asarray(w, float)
    th = np.linalg.norm(w, axis=1)
    S = skew(w)
    small = th < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5, (1 - np.cos(ths)) / ths ** 2)
    b = np.where(small, 1.0 / 6.0, (ths - np.sin(ths)) / ths ** 3)
    return np.eye(3) + a[:, None, None] * S + b[:, None, None] * (S @ S)


def refine_pose_pixels(model, pixels, points, R, t):
    """Reprojection-error refinement of one pose (R (3,3), t (3,)) with the model fixed
    (Levenberg–Marquardt on the pose vector; the analytic Jacobian of the model's
    ``project_jacobian`` when it has one, else finite differences); an unimageable
    point's residual is ``INVISIBLE_PX``. Returns (R, t)."""
    from scipy.optimize import least_squares

    def mapped(v):
        Rk, tk = poses_from_vectors(v)
        RX = points @ Rk[0].T
        return RX, RX + tk[0]

    def res(v):
        r = model.project_observed(mapped(v)[1], pixels) - pixels
        r[~np.isfinite(r)] = INVISIBLE_PX
        return r.ravel()

    def jac(v):
        RX, P = mapped(v)
        uv, JX = model.project_jacobian(P)[:2]
        dP = np.concatenate([-skew(RX) @ left_jacobian(v[None, :3])[0],
                             np.broadcast_to(np.eye(3), (len(P), 3, 3))], axis=2)
        J = JX @ dP                                                        # (N, 2, 6)
        J[~np.isfinite(uv).all(axis=1) | ~np.isfinite(J).all(axis=(1, 2))] = 0.0
        return J.reshape(-1, 6)

    sol = least_squares(res, pose_vectors(R[None], t[None]).ravel(), method="lm",
                        jac=jac if hasattr(model, "project_jacobian") else "2-point")
    Rk, tk = poses_from_vectors(sol.x)
    return Rk[0], tk[0]
