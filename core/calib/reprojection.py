"""Reprojection weights: the ray–point residual of an observation mapped to pixels.

A ray field (pixels (N, 2) px, origins (N, 3), unit directions (N, 3), model frame) is
differentiated with respect to the pixel by local affine fits over the k nearest
calibrated pixels (:func:`ray_field_derivatives`). At the depth λ of an observed point
along its ray, a pixel step moves the ray by G = (I − D Dᵀ)(dO + λ dD) (3×2); the
residual's components in the ray's (e1, e2) basis E then map to pixels by (Eᵀ G)⁻¹.
Weighting the bundle adjustment (:mod:`core.calib.bundle`) by these (M, 2, 2) matrices
makes it the first-order reprojection bundle adjustment: residuals in pixels.

Synopsis::

    W = reprojection_weights(prob, state, ray_pixels)   # (M, 2, 2)
    prob = prob.with_weights(W)
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from core.calib.bundle import RayProblem, RayState
from core.geometry import frame_of


def ray_field_derivatives(pixels: np.ndarray, origins: np.ndarray, directions: np.ndarray,
                          k: int = 9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local derivatives of a ray field with respect to the pixel.

    pixels (N, 2), origins (N, 3), directions (N, 3) unit. For each ray, a least-squares
    affine fit over its k nearest calibrated pixels gives dO/d(u,v) and dD/d(u,v), both
    (N, 3, 2); origins are first slid to the point of each ray nearest to ray i's origin
    so that the freedom along a ray does not enter. Returns (dO, dD, ok (N,) bool); ok is
    False where the neighbourhood is degenerate (collinear pixels).
    """
    px = np.asarray(pixels, float)
    n = len(px)
    k = min(k, n)
    _, idx = cKDTree(px).query(px, k=k)
    idx = idx.reshape(n, k)
    dp = px[idx] - px[:, None, :]                                 # (N,k,2)
    dd = directions[idx] - directions[:, None, :]
    on = origins[idx]
    # slide neighbour origins along their rays to the point nearest to origin i
    s = np.einsum("nki,nki->nk", origins[:, None, :] - on, directions[idx])
    do = on + s[:, :, None] * directions[idx] - origins[:, None, :]
    A = np.einsum("nki,nkj->nij", dp, dp)
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] ** 2
    tr = A[:, 0, 0] + A[:, 1, 1]
    ok = det > 1e-6 * tr ** 2
    Ainv = np.zeros_like(A)
    Ainv[ok] = np.linalg.inv(A[ok])
    dD = np.einsum("nkc,nka,nab->ncb", dd, dp, Ainv)
    dO = np.einsum("nkc,nka,nab->ncb", do, dp, Ainv)
    return dO, dD, ok


def reprojection_weights(prob: RayProblem, state: RayState, pixels: np.ndarray,
                         k: int = 9) -> np.ndarray:
    """(M, 2, 2) weights that map each observation's ray–point residual to pixels.

    pixels: (n_rays, 2) the pixel of each ray. At the depth of the observed point along
    its ray, a pixel step moves the ray by G = (I − DDᵀ)(dO + λ dD) (3×2); the residual
    in the ray's (e1, e2) basis maps to pixels by (E^T G)^-1. Observations where the
    field is degenerate get the median weight of their grid.
    """
    dO, dD, ok = ray_field_derivatives(pixels, state.origins, state.directions, k)
    ri = prob.ray_index
    X = state.mapped_points(prob)
    D = state.directions[ri]
    lam = np.einsum("mi,mi->m", X - state.origins[ri], D)
    G = dO[ri] + lam[:, None, None] * dD[ri]                      # (M,3,2)
    E = frame_of(state.directions)[ri][:, :, :2]                   # (M,3,2)
    EG = np.einsum("mia,mib->mab", E, G)                           # (M,2,2)
    det = EG[:, 0, 0] * EG[:, 1, 1] - EG[:, 0, 1] * EG[:, 1, 0]
    good = ok[ri] & np.isfinite(det) & (np.abs(det) > 1e-300)
    W = np.zeros_like(EG)
    W[good] = np.linalg.inv(EG[good])
    if not good.all():
        scal = np.sqrt(np.abs(det[good])) if good.any() else np.ones(1)
        med = 1.0 / float(np.median(scal))
        W[~good] = med * np.eye(2)
    return W
