"""Locally rectified views: finding chessboards OpenCV misses in fisheye and mirror images.

    px, method = find_chessboard_rectified(gray, (9, 6))   # (54, 2) px in gray, or None

The image is treated as an *approximate* equidistant fisheye (r = f θ around the
centre of its bright image circle; no calibration is needed) and resampled into

* perspective views (:data:`VIEW_FOV` wide) looking along the axis and along two
  rings of 6 and 8 directions, 50° and 90° off the axis, where a board near the
  rim of a wide fisheye is nearly undistorted;
* a panorama that unwraps the image circle by azimuth (angle) and radius — the
  natural view of a catadioptric ring image, where boards wrap around the centre.

The chessboard detector runs on each view; the corners are mapped back to the
original image through the same closed-form mapping used for resampling (so no
error is added beyond the interpolation of the view), then ordered by the caller.
The model guess need not be right: each view only has to be locally less curved
than the original.
"""
from __future__ import annotations

import cv2
import numpy as np

from core.targets.chessboard import find_chessboard

VIEW_FOV = 120.0  # degrees: field of view of each perspective view


def image_circle(gray: np.ndarray) -> tuple[float, float, float]:
    """(cu, cv, radius) px of the bright image circle; the image's centre and half
    diagonal when the image has no dark surround."""
    h, w = gray.shape
    small = cv2.GaussianBlur(gray, (0, 0), 3)
    mask = small > max(12, 0.15 * float(np.percentile(small, 95)))
    frac = float(mask.mean())
    if frac > 0.93 or frac < 0.05:
        return (w - 1) / 2.0, (h - 1) / 2.0, 0.5 * float(np.hypot(w, h))
    v, u = np.nonzero(mask)
    cu, cv = float(u.mean()), float(v.mean())
    r = float(np.percentile(np.hypot(u - cu, v - cv), 99.5))
    return cu, cv, r


def _rot_towards(theta: float, phi: float) -> np.ndarray:
    """Rotation taking +z to the direction at polar angle theta, azimuth phi."""
    axis = np.array([-np.sin(phi), np.cos(phi), 0.0])
    rv = axis * theta
    R, _ = cv2.Rodrigues(rv)
    return R


class _Fisheye:
    """Equidistant guess r = f θ about (cu, cv); maps rays ↔ original pixels."""

    def __init__(self, cu, cv, f):
        self.cu, self.cv, self.f = cu, cv, f

    def pixels(self, d: np.ndarray) -> np.ndarray:
        """(..., 3) directions → (..., 2) original pixels."""
        rho = np.hypot(d[..., 0], d[..., 1])
        theta = np.arctan2(rho, d[..., 2])
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(rho > 0, self.f * theta / rho, self.f)
        return np.stack([self.cu + s * d[..., 0], self.cv + s * d[..., 1]], axis=-1)


def _perspective_map(fish: _Fisheye, R: np.ndarray, fv: float, size: int):
    """Function view pixels (..., 2) → original pixels (..., 2) for one perspective view."""
    c = (size - 1) / 2.0

    def f(q):
        d = np.stack([(q[..., 0] - c) / fv, (q[..., 1] - c) / fv, np.ones(q.shape[:-1])], -1)
        return fish.pixels(d @ R.T)
    return f


def _panorama_map(cu, cv, r_in, r_out, r_mid):
    """Function panorama pixels (..., 2) → original pixels: x ~ azimuth, y ~ radius."""
    def f(q):
        phi = q[..., 0] / r_mid
        r = r_out - q[..., 1]
        return np.stack([cu + r * np.cos(phi), cv + r * np.sin(phi)], -1)
    return f


def _views(gray: np.ndarray):
    """Yield (name, mapping view pixels → original pixels, (width, height)) per view."""
    h, w = gray.shape
    cu, cv, radius = image_circle(gray)
    border = radius < 0.5 * np.hypot(w, h) - 1
    half_fov = np.radians(95.0) if border else np.radians(70.0)
    fish = _Fisheye(cu, cv, radius / half_fov)
    fv = fish.f
    size = int(np.clip(2 * fv * np.tan(np.radians(VIEW_FOV / 2)), 64, 1600))
    dirs = [(0.0, 0.0)] + [(np.radians(t), np.radians(p))
                            for t, n in ((50.0, 6), (90.0, 8)) for p in np.arange(n) * 360.0 / n
                            if np.radians(t) < half_fov]
    if border:
        r_mid = 0.6 * radius
        width = int(2 * np.pi * r_mid * 1.25)
        yield ("panorama", _panorama_map(cu, cv, 0.1 * radius, radius, r_mid),
               (width, int(0.9 * radius)))
    for theta, phi in dirs:
        yield (f"view{np.degrees(theta):.0f}/{np.degrees(phi):.0f}",
               _perspective_map(fish, _rot_towards(theta, phi), fv, size), (size, size))


def _render(gray, mapping, wh):
    w, h = wh
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    m = mapping(np.stack([xx, yy], -1)).astype(np.float32)
    return cv2.remap(gray, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=0)


VIEW_SB_FLAGS = cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE


def find_chessboard_rectified(gray: np.ndarray, size) -> tuple[np.ndarray | None, str]:
    """Corners (C*R, 2) px in ``gray`` found in a rectified view, or (None, "").

    Only views that pass OpenCV's fast ``checkChessboard`` test are searched, with
    the classic detector, then ``findChessboardCornersSB`` (:data:`VIEW_SB_FLAGS`).
    """
    h, w = gray.shape
    for _name, mapping, wh in _views(gray):
        view = _render(gray, mapping, wh)
        if not cv2.checkChessboard(view, size):
            continue
        q, m = find_chessboard(view, size, VIEW_SB_FLAGS)
        if q is None:
            continue
        px = mapping(q)
        inside = ((px[:, 0] >= 0) & (px[:, 0] <= w - 1) & (px[:, 1] >= 0) & (px[:, 1] <= h - 1))
        if inside.all():
            return px, f"rectified-{m}"
    return None, ""
