"""Clustering rays into central clusters by a 3D Hough transform, and the synthetic
perspective image of each cluster (spec §7.4, re-projection bundle adjustment).

Clustering: space around the rays is cut into ``bins``³ voxels (a cube padded around
the rays' feet, the points of each ray nearest to the point closest to all rays, and
their origins); every ray votes once for each voxel it crosses (sampled at half a
voxel). Greedily, the voxel with most votes seeds a cluster: its voters give a
least-squares centre, the cluster is every free ray passing within ``tol`` of it
(refined twice); its rays' votes are removed and the next peak is taken, until the peak
has fewer than ``min_rays`` votes. Rays left over are single-ray clusters (label −1).
A central camera gives one cluster, a stereo rig two, an oblique camera none.

Synthetic image of a cluster (spec §7.4 with the erratum): the plane's normal ``m`` is
the eigenvector of the **largest** eigenvalue of Σ l lᵀ over the cluster's unit ray
directions l — the mean viewing direction, so the rays are as perpendicular to the plane
as possible (the thesis's null vector would make the plane nearly parallel to them) —
oriented along Σ l. With the plane at distance ``f`` from the centre ``O`` and (e1, e2)
completing ``m`` to a right-handed frame, a direction l (or point Y − O) images at
``f (e1·l, e2·l) / (m·l)``.

Synopsis::

    cl = cluster_rays(origins, directions)        # RayClusters: labels (N,), centres (k, 3)
    m = plane_normal(directions[cl.labels == 0])  # (3,)
    F = image_frame(m)                            # (3, 3) rows e1, e2, m
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.geometry import frame_of

from .errors import SfmError


@dataclass(frozen=True)
class RayClusters:
    """labels (N,) int: the cluster of each ray, −1 for a single-ray cluster;
    centres (k, 3): cluster centres in the rays' frame; voxel: voxel side (length units)."""

    labels: np.ndarray
    centres: np.ndarray
    voxel: float

    @property
    def n_clusters(self) -> int:
        return len(self.centres)


def closest_point(o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(3,) point minimising Σ squared distances to lines (o, unit d) (N, 3); least squares,
    so parallel lines give the minimum-norm point."""
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    return np.linalg.lstsq(P.sum(0), np.einsum("nij,nj->i", P, o), rcond=1e-12)[0]


def line_distances(o: np.ndarray, d: np.ndarray, X: np.ndarray) -> np.ndarray:
    """(N,) distances of point X (3,) to lines (o, unit d) (N, 3)."""
    w = X - o
    return np.linalg.norm(w - np.sum(w * d, axis=1, keepdims=True) * d, axis=1)


def _votes(o, d, lo, voxel, bins):
    """(ray, voxel) pairs (K,), (K,) of the distinct voxels each ray crosses in the cube."""
    hi = lo + voxel * bins
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (lo - o) / d, (hi - o) / d
    s0 = np.nanmax(np.where(np.isfinite(a), np.minimum(a, b), -np.inf), axis=1)
    s1 = np.nanmin(np.where(np.isfinite(a), np.maximum(a, b), np.inf), axis=1)
    n = np.maximum(np.ceil((s1 - s0) / (0.5 * voxel)).astype(np.int64) + 1, 0)
    n[~(s1 > s0)] = 0
    ray = np.repeat(np.arange(len(o)), n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    s = s0[ray] + (k + 0.5) * (s1 - s0)[ray] / np.maximum(n[ray], 1)
    ijk = np.floor((o[ray] + s[:, None] * d[ray] - lo) / voxel).astype(np.int64)
    ijk = np.clip(ijk, 0, bins - 1)
    cell = (ijk[:, 0] * bins + ijk[:, 1]) * bins + ijk[:, 2]
    pairs = np.unique(ray * bins ** 3 + cell)
    return pairs // bins ** 3, pairs % bins ** 3


def cluster_rays(origins: np.ndarray, directions: np.ndarray, *, bins: int = 40,
                 min_rays: int | None = None, tol: float | None = None) -> RayClusters:
    """Central clusters of rays (module docstring).

    origins, directions: (N, 3) rays, unit directions, one frame; bins: voxels per side;
    min_rays: smallest cluster (default max(5, 2 % of N)); tol: largest ray–centre
    distance in a cluster (default 3·10⁻⁴ × the extent of the rays' feet and origins:
    rays that meet only approximately, as in a caustic, stay single-ray clusters).
    """
    o, d = np.asarray(origins, float), np.asarray(directions, float)
    if o.ndim != 2 or o.shape[1:] != (3,) or d.shape != o.shape or len(o) < 2:
        raise SfmError("cluster_rays needs (N, 3) origins and directions, N ≥ 2")
    if not (np.isfinite(o).all() and np.isfinite(d).all()):
        raise SfmError("cluster_rays: rays must be finite")
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    n = len(o)
    min_rays = max(5, int(np.ceil(0.02 * n))) if min_rays is None else int(min_rays)
    c0 = closest_point(o, d)
    feet = o + np.sum((c0 - o) * d, axis=1, keepdims=True) * d
    pts = np.vstack([feet, o])
    span = float(np.max(pts.max(0) - pts.min(0)))
    if span <= 1e-9 * (1.0 + float(np.abs(pts).max())):
        return RayClusters(np.zeros(n, np.int64), c0[None], 0.0)
    voxel = 1.5 * span / bins
    tol = 3e-4 * span if tol is None else float(tol)
    lo = pts.min(0) - 0.25 * span
    ray, cell = _votes(o, d, lo, voxel, bins)
    counts = np.bincount(cell, minlength=bins ** 3)
    labels, centres = np.full(n, -1, np.int64), []
    while counts.max() >= min_rays:
        peak = int(counts.argmax())
        members = np.unique(ray[cell == peak])
        members = members[labels[members] < 0]
        for _ in range(2):
            c = closest_point(o[members], d[members]) if len(members) >= 2 else None
            if c is None:
                break
            free = np.flatnonzero(labels < 0)
            members = free[line_distances(o[free], d[free], c) <= tol]
        if c is None or len(members) < min_rays:
            counts[peak] = 0
            continue
        labels[members] = len(centres)
        centres.append(c)
        gone = np.isin(ray, members)
        counts -= np.bincount(cell[gone], minlength=bins ** 3)
        ray, cell = ray[~gone], cell[~gone]
    return RayClusters(labels, np.array(centres).reshape(-1, 3), voxel)


def plane_normal(directions: np.ndarray) -> np.ndarray:
    """(3,) unit normal of a cluster's synthetic image plane: the eigenvector of the largest
    eigenvalue of Σ l lᵀ over the unit directions l (n, 3), oriented along Σ l."""
    L = np.asarray(directions, float)
    if L.ndim != 2 or L.shape[1] != 3 or len(L) < 1 or not np.isfinite(L).all():
        raise SfmError("plane_normal needs finite (n, 3) directions, n ≥ 1")
    L = L / np.linalg.norm(L, axis=1, keepdims=True)
    m = np.linalg.eigh(L.T @ L)[1][:, -1]
    return -m if m @ L.sum(0) < 0 else m


def image_frame(normal: np.ndarray) -> np.ndarray:
    """(3, 3) rotation whose rows are the synthetic image axes e1, e2 and the normal m."""
    return frame_of(np.asarray(normal, float)[None])[0].T
