"""The plane-induced homography of a central radially symmetric camera (docs/algorithms.md §9.4).

Once a central profile θ(r̆) is known (up to its gauge), a match's two pixels have unit
ray directions e on the sphere (:func:`unit_rays`, any angle from the axis, 90° and
beyond included), and the plane induces ``e_other ∝ H e_ref`` with a *positive* factor
for the oriented rays: a plane point X_ref = λ e_ref (λ > 0) is X_other = (R + t nᵀ) X_ref
— the ray–plane intersection and the motion in one linear map, no tan θ and no image
plane. This is eq. 10.2 *and* the second minor (eq. 10.4) of the collinearity matrix at
once; it gives a diagnostic of candidate centres, the joint refinement's model, and
each view pair's motion for the non-central refinement::

    e = unit_rays(theta, phi)                          # (N, 3), z along the axis
    H = oriented_homography(e_ref, e_other)            # (3, 3), DLT, sign: e_other · H e_ref > 0
    rad, tan = sphere_transfer(e_ref @ H.T, theta2, phi2, radius2, dtheta2)   # (N,) px each
    motions = motions_from_homography(H, distance)     # thesis frames, (r cos, r sin, -1) rays
"""
from __future__ import annotations

import cv2
import numpy as np



def unit_rays(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """(N, 3) unit directions (sin θ cos φ, sin θ sin φ, cos θ): ray angle θ from the axis
    z, azimuth φ (rad)."""
    st = np.sin(theta)
    return np.column_stack([st * np.cos(phi), st * np.sin(phi), np.cos(theta)])


def ray_directions(r: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(N, 3) directions ``(r cos θ, r sin θ, -1)`` of central cones (d = 1) in the thesis
    frame (rays below 90°; the non-central starts)."""
    return np.column_stack([r * np.cos(theta), r * np.sin(theta), -np.ones_like(r)])


def fit_homography(e_ref: np.ndarray, e_other: np.ndarray) -> np.ndarray:
    """H (3, 3), ‖H‖ = 1, with ``e_other ~ H e_ref`` (DLT on unit vectors, least squares)."""
    a = e_ref / np.linalg.norm(e_ref, axis=1, keepdims=True)
    b = e_other / np.linalg.norm(e_other, axis=1, keepdims=True)
    z = np.zeros_like(a)
    rows = np.concatenate([np.hstack([z, -b[:, 2:3] * a, b[:, 1:2] * a]),
                           np.hstack([b[:, 2:3] * a, z, -b[:, 0:1] * a])])
    return np.linalg.svd(rows, full_matrices=False)[2][-1].reshape(3, 3)


def oriented_homography(e_ref: np.ndarray, e_other: np.ndarray) -> np.ndarray:
    """:func:`fit_homography` signed so that most ``H e_ref`` point along ``e_other``."""
    H = fit_homography(e_ref, e_other)
    return H if np.mean(np.einsum("ij,ij->i", e_ref @ H.T, e_other) > 0) >= 0.5 else -H


def sphere_transfer(h: np.ndarray, theta2, phi2, radius2, dtheta2) -> tuple[np.ndarray, np.ndarray]:
    """Transfer errors of matches in the other image, px to first order: the transferred
    directions h (N, 3) (``H e_ref``, any length) against the other pixel's ray (angle θ2, azimuth φ2, at image
    radius r̆2 px where the profile's slope is dθ/dr̆ = dtheta2 rad/px), split into the
    radial error (the angle along the meridian over dθ/dr̆) and the tangential one (the
    azimuth error times r̆2). (N,) each; NaN where the transfer points more than 90° away.
    """
    h = h / np.linalg.norm(h, axis=1, keepdims=True)
    st, ct, sp, cp = np.sin(theta2), np.cos(theta2), np.sin(phi2), np.cos(phi2)
    front = h[:, 0] * st * cp + h[:, 1] * st * sp + h[:, 2] * ct
    merid = h[:, 0] * ct * cp + h[:, 1] * ct * sp - h[:, 2] * st          # ≈ Δθ
    across = -h[:, 0] * sp + h[:, 1] * cp                                 # ≈ sin θ2 Δφ
    with np.errstate(divide="ignore", invalid="ignore"):
        radial = merid / dtheta2
        scale = np.where(np.abs(st) > 1e-6, radius2 / np.abs(st), 1.0 / dtheta2)
        tangential = across * scale
    bad = ~(front > 0)
    radial[bad] = np.nan
    tangential[bad] = np.nan
    return radial, tangential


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
