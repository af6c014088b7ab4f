"""Dense matches between two views of a plane, for self-calibration (algorithms.md §9.3 input).

Synopsis::

    pair = dense_pair(img_a, img_b, step=8)         # ViewPair, both directions
    pair = densify_sparse(pts_a, pts_b, step=8)      # sparse matches → interpolated dense

``dense_pair``: OpenCV's DIS optical flow (preset "medium") from a to b and from b to a,
sampled on a pixel grid of pitch ``step`` px of each reference image, kept where the
forward–backward round trip returns within ``fb_tol`` px and the image is not black.
``densify_sparse`` interpolates sparse matches (e.g. chessboard corners matched by id,
the board's geometry unused) over their convex hull as the thesis does for its fisheye
planes: a homography-free, piecewise-cubic (Clough–Tocher) map of each image's points
into the other, sampled on each image's pixel grid.
"""
from __future__ import annotations

import cv2
import numpy as np
from scipy.interpolate import CloughTocher2DInterpolator

from .errors import SelfCalibrationError
from .radial import ViewPair


def _grid(shape, step: float) -> np.ndarray:
    h, w = shape[:2]
    u, v = np.meshgrid(np.arange(step / 2, w, step), np.arange(step / 2, h, step))
    return np.column_stack([u.ravel(), v.ravel()])


def _sample(flow: np.ndarray, px: np.ndarray) -> np.ndarray:
    m = cv2.remap(flow, px[:, 0].astype(np.float32)[None], px[:, 1].astype(np.float32)[None],
                  cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
    return m[0]


def _one_way(a: np.ndarray, b: np.ndarray, f_ab, f_ba, step: float, fb_tol: float):
    p = _grid(a.shape, step)
    p = p[a[p[:, 1].astype(int), p[:, 0].astype(int)] > 8]
    q = p + _sample(f_ab, p)
    back = q + _sample(f_ba, q)
    h, w = b.shape[:2]
    ok = (np.isfinite(back).all(axis=1) & (np.linalg.norm(back - p, axis=1) < fb_tol)
          & (q[:, 0] >= 0) & (q[:, 0] <= w - 1) & (q[:, 1] >= 0) & (q[:, 1] <= h - 1))
    return p[ok], q[ok]


def dense_pair(img_a: np.ndarray, img_b: np.ndarray, step: float = 8.0, fb_tol: float = 0.5) -> ViewPair:
    """Dense matches (both directions) between two grey images (H, W) uint8 of a plane."""
    a = np.asarray(img_a)
    b = np.asarray(img_b)
    if a.ndim == 3:
        a = cv2.cvtColor(a, cv2.COLOR_BGR2GRAY)
    if b.ndim == 3:
        b = cv2.cvtColor(b, cv2.COLOR_BGR2GRAY)
    if a.shape != b.shape:
        raise SelfCalibrationError(f"images differ in size: {a.shape[::-1]} and {b.shape[::-1]}")
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    f_ab = dis.calc(a, b, None)
    f_ba = dis.calc(b, a, None)
    p, q = _one_way(a, b, f_ab, f_ba, step, fb_tol)
    q2, p2 = _one_way(b, a, f_ba, f_ab, step, fb_tol)
    if len(p) < 50 or len(q2) < 50:
        raise SelfCalibrationError(f"dense matching found too few consistent matches ({len(p)}, {len(q2)})")
    return ViewPair(p, q, p2, q2)


def densify_sparse(pts_a: np.ndarray, pts_b: np.ndarray, step: float = 4.0) -> ViewPair:
    """Dense matches from sparse ones (N, 2) px ↔ (N, 2) px, N ≥ 4, by piecewise-cubic
    interpolation inside each image's convex hull of the matched points."""
    a = np.asarray(pts_a, float)
    b = np.asarray(pts_b, float)
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    a, b = a[ok], b[ok]
    if len(a) < 4:
        raise SelfCalibrationError(f"densifying needs at least 4 sparse matches, got {len(a)}")

    def one(src, dst):
        f = CloughTocher2DInterpolator(src, dst)
        lo, hi = src.min(axis=0), src.max(axis=0)
        u, v = np.meshgrid(np.arange(np.ceil(lo[0]), hi[0], step), np.arange(np.ceil(lo[1]), hi[1], step))
        p = np.column_stack([u.ravel(), v.ravel()])
        q = f(p)
        keep = np.isfinite(q).all(axis=1)
        return p[keep], q[keep]

    p, q = one(a, b)
    q2, p2 = one(b, a)
    return ViewPair(p, q, p2, q2)
