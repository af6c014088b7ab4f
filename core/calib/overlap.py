"""Geometry of a pixel table: which grids see the same pixels, and the reference grid.

The reference grid (docs/algorithms.md §5.1) is the one overlapping the most others (ties: the
largest image area B_i, the convex hull of its matched pixels); the overlap matrix
|B_i ∩ B_j| counts the pixels seen by both grids i and j.

Shapes: ``seen`` (K, P) bool, grid k observes table pixel p; ``grids`` a list of K
``(image_id, pixels (N, 2) px, target points (N, 3))``.

Synopsis::

    ov = overlap_matrix(table.seen)              # (K, K) int
    ref = suggest_reference(ov, hull_areas(grids))
    upp = units_per_pixel(grids)                 # target units per pixel
"""
from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import cKDTree

MIN_COMMON = 20            # pixels common to the grids of a linear initialisation


def overlap_matrix(seen: np.ndarray) -> np.ndarray:
    """(K, K) int: number of pixels seen by both grids i and j (diagonal: by grid i)."""
    s = seen.astype(np.int64)
    return s @ s.T


def hull_areas(grids) -> np.ndarray:
    """(K,) image area (px²) of the convex hull of each grid's matched pixels."""
    out = np.zeros(len(grids))
    for k, (_, px, _) in enumerate(grids):
        if len(px) >= 3:
            out[k] = cv2.contourArea(cv2.convexHull(np.asarray(px, np.float32)))
    return out


def suggest_reference(overlap: np.ndarray, areas: np.ndarray, min_common: int = MIN_COMMON) -> int:
    """Index of the grid overlapping the most others (ties broken by the largest area)."""
    K = len(overlap)
    n_over = np.array([(np.delete(overlap[k], k) >= min_common).sum() for k in range(K)])
    tot = np.array([np.delete(overlap[k], k).sum() for k in range(K)])
    return int(np.lexsort((areas, tot, n_over))[-1])


def units_per_pixel(grids) -> float:
    """Median target-units-per-pixel scale of the matches (nearest-neighbour spacing ratio)."""
    ratios = []
    for _, px, X in grids:
        if len(px) < 4:
            continue
        dist, nb = cKDTree(px).query(px, k=2)
        dq = np.linalg.norm(X[nb[:, 1]] - X, axis=1)
        ok = dist[:, 1] > 0
        ratios.append(np.median(dq[ok] / dist[ok, 1]))
    return float(np.median(ratios)) if ratios else float("nan")
