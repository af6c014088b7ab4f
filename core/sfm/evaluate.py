"""Evaluation of a reconstruction (spec §7.5): normalisation, relative distance errors,
planarity, orthogonality.

    P = normalize(points)                          # centred, Σ ‖P − centroid‖² = 1
    relative_distance_error(P, P_true)             # mean over pairs of |d − d̄| / d̄, percent
    relative_distance_error(P_x, P_y)              # the same between two methods (Y reference)
    planarity(P[planes == k])                      # mean plane-fit residual, % of scene size
    orthogonality(P, planes, [(0, 1), (1, 2)])     # mean |angle − 90°| between planes, degrees

Distances are scale-free ratios, so a reconstruction known up to scale is compared as it is;
points with NaN coordinates are left out.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.distance import pdist

from .errors import SfmError


def _points(P, what: str = "points", least: int = 1) -> np.ndarray:
    P = np.asarray(P, float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise SfmError(f"{what} must be (N, 3), got shape {P.shape}")
    if len(P) < least:
        raise SfmError(f"{what}: {len(P)} points, at least {least} needed")
    return P


def normalize(points) -> np.ndarray:
    """(N, 3) points centred on their centroid and scaled so that Σ ‖P − centroid‖² = 1."""
    P = _points(points, least=2)
    C = P - np.nanmean(P, axis=0)
    s = np.sqrt(np.nansum(C ** 2))
    if not s > 0:
        raise SfmError("normalize: all points coincide")
    return C / s


def scene_size(points) -> float:
    """Largest distance between two of the points (their units)."""
    P = _points(points, least=2)
    return float(np.nanmax(pdist(P[np.isfinite(P).all(1)])))


def relative_distance_errors(points, reference) -> np.ndarray:
    """(M,) |d_ij − d̄_ij| / d̄_ij over the pairs of points finite in both, after both sets are
    normalised (spec §7.5); reference: ground truth or the method compared against."""
    P, G = _points(points, least=2), _points(reference, "reference", least=2)
    if P.shape != G.shape:
        raise SfmError(f"points {P.shape} and reference {G.shape} differ in shape")
    ok = np.isfinite(P).all(1) & np.isfinite(G).all(1)
    if ok.sum() < 2:
        raise SfmError("relative distance error: fewer than 2 points finite in both sets")
    d, g = pdist(normalize(P[ok])), pdist(normalize(G[ok]))
    if np.any(g <= 0):
        raise SfmError("relative distance error: two reference points coincide")
    return np.abs(d - g) / g


def relative_distance_error(points, reference) -> float:
    """Mean relative distance error (percent) of points against reference (N, 3) each."""
    return float(100.0 * np.mean(relative_distance_errors(points, reference)))


def fit_plane(points) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares plane (centroid (3,), unit normal (3,)) of ≥ 3 finite points (N, 3)."""
    P = _points(points, least=3)
    P = P[np.isfinite(P).all(1)]
    if len(P) < 3:
        raise SfmError("plane fit: fewer than 3 finite points")
    c = P.mean(0)
    _, s, Vt = np.linalg.svd(P - c, full_matrices=False)
    if s[1] <= 1e-12 * max(s[0], 1e-300):
        raise SfmError("plane fit: the points are collinear")
    return c, Vt[2]


def planarity(points, size: float | None = None) -> float:
    """Mean distance of the points (N, 3) to their least-squares plane, in percent of
    ``size`` (default: the points' own largest inter-point distance)."""
    c, n = fit_plane(points)
    P = np.asarray(points, float)
    P = P[np.isfinite(P).all(1)]
    size = scene_size(P) if size is None else float(size)
    return float(100.0 * np.mean(np.abs((P - c) @ n)) / size)


def orthogonality(points, planes, pairs) -> float:
    """Mean |angle − 90°| (degrees) between the least-squares planes of the labelled point
    sets: points (N, 3), planes (N,) int labels, pairs: (label, label) that should be
    perpendicular."""
    P = _points(points)
    lab = np.asarray(planes)
    if lab.shape != (len(P),):
        raise SfmError(f"plane labels must be ({len(P)},), got {lab.shape}")
    if not len(pairs):
        raise SfmError("orthogonality: no plane pairs given")
    normals = {k: fit_plane(P[lab == k])[1] for k in {int(x) for pair in pairs for x in pair}}
    dev = [abs(90.0 - np.degrees(np.arccos(min(abs(normals[a] @ normals[b]), 1.0))))
           for a, b in pairs]
    return float(np.mean(dev))
