"""Dense matches between two views of a plane, for self-calibration (algorithms.md §9.3 input).

Synopsis::

    pair = dense_pair(img_a, img_b, step=8)         # ViewPair, both directions
    pair = densify_sparse(pts_a, pts_b, step=8)      # sparse matches → interpolated dense

``dense_pair``: :func:`.matching.dis_matches` both ways (OpenCV's DIS optical flow from a
to b and from b to a, sampled on a pixel grid of pitch ``step`` px of each reference image,
kept where the forward–backward round trip returns within ``fb_tol`` px and the image is
not black and is textured), DIS refined down to half resolution only (``finest_scale=1``,
the preset's own: full resolution adds matches near a plane's rim that the radial
solver's rank test was not tuned on).
``densify_sparse`` interpolates sparse matches (e.g. chessboard corners matched by id,
the board's geometry unused) over their convex hull as the thesis does for its fisheye
planes: a homography-free, piecewise-cubic (Clough–Tocher) map of each image's points
into the other, sampled on each image's pixel grid.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CloughTocher2DInterpolator

from .errors import SelfCalibrationError
from .matching import check_pair, dis_matches, two_way_flow
from .radial import ViewPair


def dense_pair(img_a: np.ndarray, img_b: np.ndarray, step: float = 8.0, fb_tol: float = 0.5) -> ViewPair:
    """Dense matches (both directions) between two grey images (H, W) uint8 of a plane."""
    a, b = check_pair(img_a, img_b)
    f_ab, f_ba = two_way_flow(a, b, finest_scale=1)
    ab = dis_matches(a, b, step=step, fb_tol=fb_tol, flows=(f_ab, f_ba))
    ba = dis_matches(b, a, step=step, fb_tol=fb_tol, flows=(f_ba, f_ab))
    return ViewPair(ab.src, ab.dst, ba.dst, ba.src)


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
