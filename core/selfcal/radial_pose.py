"""The plane-induced homography of a central radially symmetric camera (docs/algorithms.md §9.4).

Once a central profile r(r̆) is known (up to its scale), a match's two pixels have
ray directions ``e = (r cos θ, r sin θ, -1)`` from the centre (0, 0, 1) of the thesis
frame, and the plane induces ``e1 ~ H e2``. This is eq. 10.2 *and* the second minor
(eq. 10.4) of the collinearity matrix at once; it scores candidate distortion centres
and gives each view pair's motion for the non-central refinement::

    H = fit_homography(e_ref, e_other)                 # (3, 3), DLT on unit rays
    err = transfer_px(H, pol, profile_fn, px_per_unit) # (N,) px, NaN outside the profile
    motions = motions_from_homography(H, distance)     # [(R, t, plane)] thesis frames
"""
from __future__ import annotations

from typing import Callable

import cv2
import numpy as np

from .radial_circles import Polar

ProfileFn = Callable[[np.ndarray], np.ndarray]


def ray_directions(r: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(N, 3) directions ``(r cos θ, r sin θ, -1)`` of central cones (d = 1)."""
    return np.column_stack([r * np.cos(theta), r * np.sin(theta), -np.ones_like(r)])


def fit_homography(e_ref: np.ndarray, e_other: np.ndarray) -> np.ndarray:
    """H (3, 3), ‖H‖ = 1, with ``e_other ~ H e_ref`` (DLT on unit vectors, least squares)."""
    a = e_ref / np.linalg.norm(e_ref, axis=1, keepdims=True)
    b = e_other / np.linalg.norm(e_other, axis=1, keepdims=True)
    z = np.zeros_like(a)
    rows = np.concatenate([np.hstack([z, -b[:, 2:3] * a, b[:, 1:2] * a]),
                           np.hstack([b[:, 2:3] * a, z, -b[:, 0:1] * a])])
    return np.linalg.svd(rows, full_matrices=False)[2][-1].reshape(3, 3)


def transfer_px(H: np.ndarray, pol: Polar, profile: ProfileFn, px_per_unit: float) -> np.ndarray:
    """Distances (N,) between each other-image point and the transfer of its reference
    point by H, on the undistorted plane z = 0 of the thesis frame (points r (cos θ,
    sin θ)), converted to px by ``px_per_unit``; NaN outside the profile's radii."""
    e = ray_directions(profile(pol.r_ref), pol.beta) @ H.T
    with np.errstate(invalid="ignore", divide="ignore"):
        x, y = -e[:, 0] / e[:, 2], -e[:, 1] / e[:, 2]
    r1 = profile(pol.r_other)
    return px_per_unit * np.hypot(x - r1 * np.cos(pol.alpha), y - r1 * np.sin(pol.alpha))


def motions_from_homography(H: np.ndarray, distance: float) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The (up to 4) decompositions ``H ~ R + t' n'ᵀ`` as thesis-frame motions.

    Frames centred on the camera centre (0, 0, 1): ``X' = X - e3``; the plane's distance
    from the reference centre is set to ``distance`` (central data cannot fix it).
    Returns [(R (3, 3), t (3,), plane (3,))] with ``X_other = R X_ref + t``.
    """
    e3 = np.array([0.0, 0.0, 1.0])
    Hn = H / np.cbrt(np.linalg.det(H)) if np.linalg.det(H) != 0 else H
    _, Rs, ts, ns = cv2.decomposeHomographyMat(Hn, np.eye(3))
    out = []
    for R, t_, n_ in zip(Rs, ts, ns):
        t_p = t_.ravel() * distance                         # t' (primed frames)
        n_p = n_.ravel() / distance                         # n'ᵀ X' = 1
        t = t_p - R @ e3 + e3
        plane = n_p / (1 + n_p[2])                          # n'ᵀ (X - e3) = 1
        out.append((R, t, plane))
    return out
