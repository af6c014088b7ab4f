"""What a 3D view draws of a calibrated camera: its frustum (the rays through the edge of
its calibrated area, for any model) and the posed boards, camera- or board-centred.

Synopsis::

    o, e = frustum(cal.model, depth=0.5)          # (K, 3) ray origins, (K, 3) ends, model frame
    seg = centre_ray(cal.model, depth=0.5)        # (2, 3): the viewing direction
    Xb = into_frame(X, *cal.pose("img3"))         # model-frame points into board img3's frame

Frames: a calibration's model frame (``cal.frame``: the camera for parametric models,
the reference board ``grid:0`` for generic ones); board poses map ``X_model = R X + t``.
"""
from __future__ import annotations

import numpy as np

from core.calib.errors import CalibrationError
from core.calib.imagemaps import calibrated_outline

#: at most this many rays along the outline
FRUSTUM_RAYS = 64


def frustum(model, depth: float, step: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """(origins (K, 3), ends (K, 3)): rays of ``model`` through the outline of its
    calibrated area (the image border for a model defined everywhere), from their
    origins to ``depth`` along them (model units), in the order of the outline; the
    largest outline only (K ≤ FRUSTUM_RAYS)."""
    if not np.isfinite(depth) or depth <= 0:
        raise CalibrationError(f"the frustum depth must be positive, got {depth!r}")
    _frac, lines = calibrated_outline(model, step)
    if not lines:
        raise CalibrationError("the model has no calibrated area to draw")
    line = max(lines, key=len)
    line = line[np.linspace(0, len(line) - 1, min(len(line), FRUSTUM_RAYS)).astype(int)]
    o, d = model.unproject(line)
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    return o[ok], o[ok] + depth * d[ok]


def centre_ray(model, depth: float) -> np.ndarray | None:
    """(2, 3) the ray of the image centre from its origin to ``depth`` (the viewing
    direction a frustum is drawn around), or None where the model has no ray there."""
    w, h = model.image_size
    o, d = model.unproject(np.array([[(w - 1) / 2.0, (h - 1) / 2.0]]))
    if not (np.isfinite(o).all() and np.isfinite(d).all()):
        return None
    return np.vstack([o, o + depth * d])


def into_frame(points, R, t) -> np.ndarray:
    """Model-frame points (N, 3) into the frame posed by (R (3, 3), t (3,)) in the model
    frame, ``X_model = R Y + t``: a board's pose, or a camera frame (R, centre)."""
    X = np.asarray(points, float).reshape(-1, 3)
    return (X - np.asarray(t, float)) @ np.asarray(R, float)
