"""Relative motion of two central cameras by OpenCV's five-point essential matrix.

The 8-point essential matrix of spec §7.1 (two central cameras) is degenerate when the
scene is planar — a chessboard seen from two poses gives a 3-dimensional null space and
no consensus — while the five-point solver is not. :func:`five_point_motion` runs
``cv2.findEssentialMat`` (USAC) and ``cv2.recoverPose`` on the rays pointing into the
front half-space of both cameras (direction z > ``MIN_Z``), as normalised image points
(x/z, y/z) about each camera's centre (OpenCV's USAC with local optimisation, which
polishes the model on its inliers); the reconstruction pipeline uses it where the
8-point motion fails or fits worse. Convention as :func:`core.sfm.motion.relative_motion`:
X1 = R X2 + t, ‖t_centres‖ = 1.

:func:`five_point_with_scale` is the spec's fallback for other pairs with this solver: R
from the central approximation (each camera's rays taken through their closest point),
then t linearly with its scale from the full constraint
(:func:`core.sfm.motion.translation_with_scale`).
"""
from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from core.geometry import MAD_TO_SIGMA

from .clusters import closest_point
from .errors import SfmError
from .motion import RelativeMotion, angular_residuals, translation_with_scale

MIN_Z = 0.1                 # rays closer than ~84° to the optical axis are used
MIN_RAYS = 8
LOOSE = 1e-2                # first RANSAC bound (normalised image distance)
PLANE_SHARE = 0.5           # share of the front rays a homography must explain: a plane


def five_point_motion(o1, d1, o2, d2, *, threshold: float | None = None, seed: int = 0,
                      nullity: int = -1, warnings=()) -> RelativeMotion | None:
    """RelativeMotion of two central cameras from matched rays (N, 3) each (model frames,
    all origins at the camera's centre), or None with fewer than 8 usable rays or no
    decomposition in front of both cameras. threshold: RANSAC bound on the normalised
    image distance (≈ rad); None: a pass at ``LOOSE``, then the inliers within 3 robust σ
    of the angular residuals (:func:`core.sfm.motion.angular_residuals`), at most
    ``LOOSE``. nullity, warnings: carried into the result."""
    o1, d1, o2, d2 = (np.asarray(a, float) for a in (o1, d1, o2, d2))
    front = (d1[:, 2] > MIN_Z) & (d2[:, 2] > MIN_Z) & np.isfinite(d1).all(1) & \
        np.isfinite(d2).all(1)
    if front.sum() < MIN_RAYS:
        return None
    x1 = d1[front, :2] / d1[front, 2:]
    x2 = d2[front, :2] / d2[front, 2:]
    cv2.setRNGSeed(int(seed))
    E, mask = cv2.findEssentialMat(x1, x2, np.eye(3), method=cv2.USAC_ACCURATE, prob=0.999,
                                   threshold=float(threshold or LOOSE))
    if E is None or E.shape != (3, 3):
        return None
    n, R21, t21, mask = cv2.recoverPose(E, x1, x2, np.eye(3), mask=mask)
    if n < MIN_RAYS:
        return None
    c1, c2 = o1[front].mean(0), o2[front].mean(0)
    R = R21.T
    t = c1 - R @ c2 - R @ t21.ravel() / np.linalg.norm(t21)
    inliers = np.zeros(len(d1), bool)
    inliers[np.flatnonzero(front)[mask.ravel() > 0]] = True
    if threshold is None:
        r = angular_residuals(R, t, o1, d1, o2, d2)
        bound = min(3 * MAD_TO_SIGMA * float(np.median(r[inliers])), LOOSE)
        inliers = r <= max(bound, 1e-12)
    return RelativeMotion(R, t, False, int(nullity), "five-point", inliers,
                          tuple(warnings) + (f"8-point essential matrix failed or fitted worse: "
                                             f"OpenCV's five-point solver on {int(n)} rays",))


def five_point_with_scale(o1, d1, o2, d2, *, seed: int = 0, nullity: int = -1,
                          warnings=()) -> RelativeMotion | None:
    """RelativeMotion of any two cameras: R by :func:`five_point_motion` on the central
    approximation, t with its scale from the rays; None where either fails."""
    o1, d1, o2, d2 = (np.asarray(a, float) for a in (o1, d1, o2, d2))
    c1, c2 = closest_point(o1, d1), closest_point(o2, d2)
    m = five_point_motion(np.broadcast_to(c1, o1.shape), d1, np.broadcast_to(c2, o2.shape), d2,
                          seed=seed, nullity=nullity)
    if m is None:
        return None
    try:
        t = translation_with_scale(m.R, o1[m.inliers], d1[m.inliers], o2[m.inliers],
                                   d2[m.inliers])
    except SfmError:
        return None
    return replace(m, t=t, scale_known=True, method="five-point+scale", warnings=tuple(
        warnings) + ("linear motion without consensus: R from OpenCV's five-point solver on "
                     "the central approximation, t linearly with scale",))


def plane_motions(o1, d1, o2, d2, *, seed: int = 0, nullity: int = -1,
                  warnings=()) -> list[RelativeMotion]:
    """The motions of two central cameras that explain their rays by a plane: the
    decompositions (``cv2.decomposeHomographyMat``) of the USAC homography of the front
    rays' normalised image points with every point in front of both cameras — the two
    interpretations two views of a plane admit. Same conventions as
    :func:`five_point_motion`; an empty list where no homography explains ``PLANE_SHARE``
    of the front rays (the scene is not a plane)."""
    o1, d1, o2, d2 = (np.asarray(a, float) for a in (o1, d1, o2, d2))
    front = (d1[:, 2] > MIN_Z) & (d2[:, 2] > MIN_Z)
    if front.sum() < MIN_RAYS:
        return []
    x1, x2 = d1[front, :2] / d1[front, 2:], d2[front, :2] / d2[front, 2:]
    cv2.setRNGSeed(int(seed))
    H, mask = cv2.findHomography(x1, x2, cv2.USAC_ACCURATE, LOOSE)
    if H is None or mask.mean() < PLANE_SHARE:
        return []
    c1, c2 = o1[front].mean(0), o2[front].mean(0)
    out = []
    for R21, t21, _ in zip(*cv2.decomposeHomographyMat(H, np.eye(3))[1:]):
        n = np.linalg.norm(t21)
        if not n > 0:
            continue
        R = R21.T
        t = c1 - R @ c2 - R @ t21.ravel() / n
        r = angular_residuals(R, t, o1, d1, o2, d2)
        inl = r <= min(3 * MAD_TO_SIGMA * float(np.median(r)), LOOSE)
        if np.isfinite(r[front][mask.ravel() > 0]).all():
            out.append(RelativeMotion(R, t, False, int(nullity), "plane", inl, tuple(warnings) + (
                "a plane's homography: one of the motions two views of a plane admit",)))
    return out
