"""Colours shared by the views: point / image status and a residual colour map."""
from __future__ import annotations

import numpy as np

from core.matches import AUTO, EDITED, REJECTED

# (r, g, b) 0..255
STATUS_RGB = {AUTO: (64, 200, 96), EDITED: (255, 176, 32), REJECTED: (230, 60, 60)}
FAILED_RGB = (140, 140, 150)
SELECTED_RGB = (80, 170, 255)
UNSTABLE_RGB = (235, 60, 235)   # ring of a corner whose refinement was unstable
FLAGGED_RGB = (255, 40, 40)     # ring of a residual outlier flagged by a calibration
ACCENT_RGB = (80, 170, 255)

# A perceptual blue -> yellow -> red ramp (control points of a viridis-like map, then red).
_RAMP = np.array([
    [68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37], [240, 60, 40],
], float)


def residual_vmax(values: np.ndarray) -> float:
    """The top of :func:`residual_rgb`'s scale by default: the 95th percentile of the finite
    values (1.0 without any), at least 1e-9."""
    v = np.asarray(values, float).reshape(-1)
    v = v[np.isfinite(v)]
    return max(float(np.percentile(v, 95)) if v.size else 1.0, 1e-9)


def residual_rgb(values: np.ndarray, vmax: float | None = None) -> np.ndarray:
    """Colours (N, 3) uint8 of residuals (N,) px, 0 → dark blue, ``vmax`` or above → red.

    ``vmax`` defaults to the 95th percentile of the finite values; NaN → grey.
    """
    v = np.asarray(values, float).reshape(-1)
    finite = np.isfinite(v)
    vmax = residual_vmax(v) if vmax is None else max(vmax, 1e-9)
    x = np.clip(np.where(finite, v, 0.0) / vmax, 0, 1) * (len(_RAMP) - 1)
    i = np.minimum(np.floor(x).astype(int), len(_RAMP) - 2)
    f = (x - i)[:, None]
    rgb = _RAMP[i] * (1 - f) + _RAMP[i + 1] * f
    rgb[~finite] = FAILED_RGB
    return rgb.astype(np.uint8)


def status_rgb(status: np.ndarray) -> np.ndarray:
    """Colours (N, 3) uint8 of point status codes (N,)."""
    s = np.asarray(status).reshape(-1)
    out = np.empty((len(s), 3), np.uint8)
    for code, rgb in STATUS_RGB.items():
        out[s == code] = rgb
    return out
