"""Geometry of a radially symmetric camera viewing a plane (algorithms.md §9.1–§9.2, re-derived).

Frame of each camera (the thesis's): the z axis is the symmetry (optical) axis; the
pixel at polar angle θ on distortion circle r̆ sees the line through the cone vertex
``(0, 0, d)`` and the base point ``(r cos θ, r sin θ, 0)``. Lines are unoriented, so a
world reflection ``z → -z`` maps (r, d) to (r, -d) and leaves every equation unchanged.

Two views: the plane is ``A x + B y + C z = 1`` in camera-2 coordinates and
``X1 = R X2 + t`` maps camera 2 to camera 1. Synopsis::

    a, b = coupled_variables(R, t, plane)          # (3, 2), (3, 3)
    P = plane_point(r2, d2, beta, plane)           # (N, 4) homogeneous, camera 2
    e_az = azimuth_minor(alpha, beta, r2, d2, a, b)           # eq. 10.2, (N,)
    e_rad = radial_minor(alpha, beta, r1, d1, r2, d2, a, b, plane)   # eq. 10.4, (N,)

Derivation (checked by ``tests/core/test_selfcal_radial_misprints.py``): the ray point
``(λ r2 cβ, λ r2 sβ, d2 (1 - λ))`` meets the plane at
``λ = (1 - C d2) / (A r2 cβ + B r2 sβ - C d2)``, i.e. the homogeneous point
``(r2 cβ (1 - C d2), r2 sβ (1 - C d2), d2 (A r2 cβ + B r2 sβ - 1), A r2 cβ + B r2 sβ - C d2)``.
Its camera-1 image ``R X + t W`` divided by ``d2`` has first two rows
``r2 cβ k_i1 + r2 sβ k_i2 + b_i3`` with ``k_ij = (r2/d2) a_ij + r2 b_ij`` and

* ``a_i1 = R_i1 + A t_i``, ``a_i2 = R_i2 + B t_i``;
* ``b_i1 = -C R_i1 + A R_i3``, ``b_i2 = -C R_i2 + B R_i3``, ``b_i3 = -R_i3 - C t_i``.

Eq. 10.2 says this point lies in the half-plane at azimuth α; eq. 10.4 (the second
minor of the collinearity matrix) says it lies on the cone (r1, d1) of image 1.
"""
from __future__ import annotations

import numpy as np


def coupled_variables(R: np.ndarray, t: np.ndarray, plane: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The coupled variables of eq. 10.2 for all three rows i.

    R: (3, 3), t: (3,) camera 2 → camera 1; plane: (A, B, C) in camera 2.
    Returns a (3, 2) with ``a[i, j] = R[i, j] + n_j t_i`` (n = (A, B)) and b (3, 3) with
    columns ``-C R_i1 + A R_i3``, ``-C R_i2 + B R_i3``, ``-R_i3 - C t_i``.
    """
    R = np.asarray(R, float)
    t = np.asarray(t, float)
    A, B, C = (float(x) for x in plane)
    a = R[:, :2] + np.outer(t, [A, B])
    b = np.column_stack([-C * R[:, 0] + A * R[:, 2], -C * R[:, 1] + B * R[:, 2], -R[:, 2] - C * t])
    return a, b


def plane_point(r2, d2, beta, plane) -> np.ndarray:
    """Homogeneous camera-2 point (N, 4) where the ray of (r2, d2, β) meets the plane."""
    r2, d2, beta = np.broadcast_arrays(*(np.asarray(x, float) for x in (r2, d2, beta)))
    A, B, C = (float(x) for x in plane)
    cb, sb = np.cos(beta), np.sin(beta)
    lin = A * r2 * cb + B * r2 * sb
    return np.stack([r2 * cb * (1 - C * d2), r2 * sb * (1 - C * d2), d2 * (lin - 1),
                     lin - C * d2], axis=-1)


def azimuth_rows(alpha, beta) -> np.ndarray:
    """Rows (N, 6) of Γ acting on Σ = (k21, k22, k11, k12, b23, b13) (algorithms.md §9.3)."""
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    return np.stack([ca * cb, ca * sb, -sa * cb, -sa * sb, ca, -sa], axis=-1)


def sigma_of(r2, d2, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Σ (6,) (or (N, 6) for arrays r2, d2) of a circle (r2, d2) under coupled variables a, b."""
    r2 = np.asarray(r2, float)[..., None]
    d2 = np.asarray(d2, float)[..., None]
    k = (r2 / d2) * np.array([a[1, 0], a[1, 1], a[0, 0], a[0, 1]]) \
        + r2 * np.array([b[1, 0], b[1, 1], b[0, 0], b[0, 1]])
    tail = np.broadcast_to(np.array([b[1, 2], b[0, 2]]), k.shape[:-1] + (2,))
    return np.concatenate([k, tail], axis=-1)


def azimuth_minor(alpha, beta, r2, d2, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Eq. 10.2 residuals (N,): ``cα[cβ k21 + sβ k22 + b23] - sα[cβ k11 + sβ k12 + b13]``."""
    return np.einsum("...j,...j->...", azimuth_rows(alpha, beta), sigma_of(r2, d2, a, b))


def camera1_point(r2, d2, beta, a: np.ndarray, b: np.ndarray, plane) -> np.ndarray:
    """The plane point of (r2, d2, β) in camera 1, homogeneous and divided by d2 (N, 4):
    rows i = 1..3 ``r2 cβ k_i1 + r2 sβ k_i2 + b_i3`` and ``W = (r2/d2)(A cβ + B sβ) - C``."""
    r2, d2, beta = np.broadcast_arrays(*(np.asarray(x, float) for x in (r2, d2, beta)))
    A, B, C = (float(x) for x in plane)
    cb, sb = np.cos(beta), np.sin(beta)
    k1 = (r2 / d2)[..., None] * a[:, 0] + r2[..., None] * b[:, 0]            # (N, 3)
    k2 = (r2 / d2)[..., None] * a[:, 1] + r2[..., None] * b[:, 1]
    xyz = cb[..., None] * k1 + sb[..., None] * k2 + b[:, 2]
    W = (r2 / d2) * (A * cb + B * sb) - C
    return np.concatenate([xyz, W[..., None]], axis=-1)


def radial_minor(alpha, beta, r1, d1, r2, d2, a: np.ndarray, b: np.ndarray, plane) -> np.ndarray:
    """Eq. 10.4 residuals (N,): the camera-1 point (X, Y, Z, W) of :func:`camera1_point`
    lies on the cone (r1, d1): ``d1 (cα X + sα Y) + r1 Z - r1 d1 W = 0``."""
    X = camera1_point(r2, d2, beta, a, b, plane)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return d1 * (ca * X[..., 0] + sa * X[..., 1]) + r1 * X[..., 2] - r1 * d1 * X[..., 3]
