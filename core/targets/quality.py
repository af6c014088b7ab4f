"""Per-point quality flags after calibration: residual outliers.

    mask = residual_outliers(res)                 # res (N,) px → (N,) bool
    mark_residual_outliers(ms, {image_id: res})   # sets FLAG_RESIDUAL_OUTLIER bits

An outlier is a residual above ``max(floor_px, median + k · 1.4826 · MAD)`` over
all given residuals (a robust k-sigma rule; MAD = median absolute deviation).
Flags only inform the review: no point's status is changed.
"""
from __future__ import annotations

import numpy as np

from core.matches import FLAG_RESIDUAL_OUTLIER, MatchSet


def outlier_threshold(residuals, k: float = 5.0, floor_px: float = 1.0) -> float:
    """The residual (px) above which a point is an outlier (NaN residuals ignored)."""
    r = np.asarray(residuals, float).ravel()
    r = r[np.isfinite(r)]
    if r.size == 0:
        return float("inf")
    med = float(np.median(r))
    mad = float(np.median(np.abs(r - med)))
    return max(float(floor_px), med + k * 1.4826 * mad)


def residual_outliers(residuals, k: float = 5.0, floor_px: float = 1.0) -> np.ndarray:
    """(N,) bool: residual (N,) px above :func:`outlier_threshold`."""
    r = np.asarray(residuals, float).ravel()
    with np.errstate(invalid="ignore"):
        return r > outlier_threshold(r, k, floor_px)


def mark_residual_outliers(ms: MatchSet, residuals: dict, k: float = 5.0,
                           floor_px: float = 1.0) -> int:
    """Set (and clear) FLAG_RESIDUAL_OUTLIER from per-image residuals (len(image),) px.

    The threshold is computed over all images together; images not in ``residuals``
    keep their flags. Returns the number of flagged points.
    """
    for iid, r in residuals.items():
        if len(np.ravel(r)) != len(ms[iid]):
            raise ValueError(f"image {iid}: {len(np.ravel(r))} residuals for {len(ms[iid])} points")
    thr = outlier_threshold(np.concatenate([np.ravel(r) for r in residuals.values()])
                            if residuals else [], k, floor_px)
    n = 0
    for iid, r in residuals.items():
        im = ms[iid]
        with np.errstate(invalid="ignore"):
            out = np.asarray(r, float).ravel() > thr
        flags = im.point_flags & np.uint8(~FLAG_RESIDUAL_OUTLIER & 0xFF)
        flags[out] |= FLAG_RESIDUAL_OUTLIER
        im.point_flags = flags
        n += int(out.sum())
    return n
