"""Matches between images of calibrated cameras, filtered by the generic epipolar constraint.

    m, motion = match_images(img1, img2, model1, model2)   # SIFT, then the filter below
    pairs = match_all(images, models, ratio=0.75, threshold=2.0, seed=0)   # every i < j
    m, motion = filter_matches(model1, model2, px1, px2)   # pixel matches (N, 2) ↔ (N, 2)
    view, point, pixel = tracks_from_pairs([m01, m12, m02])  # arrays of core.sfm Tracks

The pixel matches come from anywhere: SIFT (:func:`match_images`: Lowe's ratio test both
ways, mutual best only, :func:`core.features.sift_matches`), board corners by id, or a
hand-made list. Each match becomes a pair
of rays (``unproject`` of both models); :func:`core.sfm.motion.relative_motion` estimates the motion in RANSAC
(``X1 = R X2 + t``, its own adaptive inlier bound) and is refitted on its inliers
without RANSAC; a match is kept when
its rays nearly meet under that motion: its residual (:func:`ray_residuals`, pixels) is
at most ``threshold_px``. The motion is refitted on the kept matches and the matches
re-flagged until the kept set no longer changes (at most ``REFITS`` fits). Matches whose
pixel has no ray are outliers with an infinite residual.
"""
from __future__ import annotations

import cv2
import numpy as np

from core.features import FeatureError, sift_matches
from core.jobs import Reporter
from core.sfm.errors import SfmError
from core.sfm.match_edits import AUTO, OUTLIER, PairMatches
from core.sfm.motion import relative_motion

#: a match is kept when its residual is at most this many pixels (default of the filter)
THRESHOLD_PX = 2.0
MIN_MATCHES = 8
REFITS = 5        # refits of the motion on the kept matches at most


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) angle (rad) between the rows of a and b (N, 3), accurate near 0."""
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def pixel_angle(model, pixels: np.ndarray) -> np.ndarray:
    """(N,) angle (rad) between the rays half a pixel before and after each pixel (N, 2),
    along u and along v (their mean where both exist): the camera's angular resolution
    there; NaN where neither has rays."""
    px = np.asarray(pixels, float).reshape(-1, 2)
    out = []
    for step in ((0.5, 0.0), (0.0, 0.5)):
        _, da = model.unproject(px - step)
        _, db = model.unproject(px + step)
        out.append(_angle(da, db))
    both = np.vstack(out)
    with np.errstate(invalid="ignore"):
        n = np.isfinite(both).sum(0)
        return np.where(n > 0, np.nansum(both, 0) / np.maximum(n, 1), np.nan)


def _closest(o1, d1, o2, d2):
    """Parameters (s1, s2) of the mutually closest points of rays o + s d (N each), and
    whether the rays are parallel (there s1 = s2 = inf)."""
    w = o1 - o2
    b = np.einsum("ij,ij->i", d1, d2)
    dd, e = np.einsum("ij,ij->i", d1, w), np.einsum("ij,ij->i", d2, w)
    den = 1.0 - b * b
    par = den < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        s1 = np.where(par, np.inf, (b * e - dd) / den)
        s2 = np.where(par, np.inf, (e - b * dd) / den)
    return s1, s2, par


def ray_residuals(model1, model2, px1, px2, R, t) -> np.ndarray:
    """(N,) epipolar residual (px) of matches px1 (N, 2) ↔ px2 (N, 2) under X1 = R X2 + t.

    With both rays in camera 1's frame, Q1 and Q2 are their mutually closest points. The
    residual is the smaller of the angle at which camera 1 sees Q2 off its ray and the
    angle at which camera 2 sees Q1 off its ray, each divided by :func:`pixel_angle` of
    that camera at its pixel: about the distance (px) of a pixel from the epipolar curve
    of its match, in the image where it is smaller. Rays meeting behind either origin, or
    a pixel without a ray, give inf; parallel rays (a point at infinity) give their angle
    in pixels of the finer camera.
    """
    R, t = np.asarray(R, float), np.asarray(t, float).reshape(3)
    o1, d1 = model1.unproject(np.asarray(px1, float).reshape(-1, 2))
    o2, d2 = model2.unproject(np.asarray(px2, float).reshape(-1, 2))
    o2, d2 = o2 @ R.T + t, d2 @ R.T
    ifov1, ifov2 = pixel_angle(model1, px1), pixel_angle(model2, px2)
    s1, s2, par = _closest(o1, d1, o2, d2)
    with np.errstate(invalid="ignore"):
        q1, q2 = o1 + s1[:, None] * d1, o2 + s2[:, None] * d2
        res = np.fmin(_angle(q2 - o1, d1) / ifov1, _angle(q1 - o2, d2) / ifov2)
        res = np.where((s1 <= 0) | (s2 <= 0), np.inf, res)
        parallel = _angle(d1, d2) / np.fmin(ifov1, ifov2)
    res = np.where(par, parallel, res)
    return np.where(np.isnan(res), np.inf, res)


def filter_matches(model1, model2, px1, px2, *, views=(0, 1), threshold_px: float = THRESHOLD_PX,
                   seed: int = 0):
    """(PairMatches, RelativeMotion): matches px1 (N, 2) ↔ px2 (N, 2) of ``views`` flagged
    AUTO (residual ≤ threshold_px) or OUTLIER, and the motion (X1 = R X2 + t) last fitted
    (its ``inliers`` refer to the rows it was fitted on; the flags are the matches' status).

    Raises ``core.sfm.errors.SfmError`` (from the motion) when fewer than the motion needs
    have rays, or no motion is found."""
    px1 = np.asarray(px1, float).reshape(-1, 2)
    px2 = np.asarray(px2, float).reshape(-1, 2)
    o1, d1 = model1.unproject(px1)
    o2, d2 = model2.unproject(px2)
    ok = np.isfinite(o1).all(1) & np.isfinite(d1).all(1) & np.isfinite(o2).all(1) & np.isfinite(d2).all(1)
    def residual(R, t):
        return ray_residuals(model1, model2, px1[ok], px2[ok], R, t)
    motion = relative_motion(o1[ok], d1[ok], o2[ok], d2[ok], ransac=True, seed=seed)
    keep = np.zeros(len(px1), bool)
    keep[np.flatnonzero(ok)[motion.inliers]] = True
    res = np.full(len(px1), np.inf)
    for _ in range(REFITS):     # the motion of every kept match, until the kept set is stable
        if keep.sum() >= MIN_MATCHES:
            try:
                motion = relative_motion(o1[keep], d1[keep], o2[keep], d2[keep], ransac=False)
            except SfmError:
                pass                 # keep the last motion
        res[ok] = residual(motion.R, motion.t)
        if np.array_equal(res <= threshold_px, keep):
            break
        keep = res <= threshold_px
    status = np.where(res <= threshold_px, AUTO, OUTLIER).astype(np.int8)
    return PairMatches.from_pixels(views, px1, px2, status, res), motion


def match_images(image1, image2, model1, model2, *, views=(0, 1), ratio: float = 0.75,
                 n_features: int = 4000, threshold_px: float = THRESHOLD_PX, seed: int = 0,
                 cancel=None):
    """(PairMatches, RelativeMotion) of two images (H, W) grey or (H, W, 3) RGB uint8 taken
    by ``model1`` and ``model2``: SIFT matches (ratio test both ways, mutual best), then
    :func:`filter_matches`. SfmError when SIFT finds no match or no motion is found."""
    grey = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) if x.ndim == 3 else x for x in (image1, image2)]
    try:
        src, dst, _ = sift_matches(*grey, ratio=ratio, n_features=n_features, cancel=cancel)
    except FeatureError as e:
        raise SfmError(f"SIFT: {e}") from None
    return filter_matches(model1, model2, src, dst, views=views, threshold_px=threshold_px,
                          seed=seed)


def match_all(images, models, ratio, threshold, seed, progress=None, cancel=None):
    """PairMatches of every pair of images (i < j): SIFT, then the epipolar filter. A pair
    that cannot be matched is left out; SfmError (naming why) when none can."""
    todo = [(i, j) for i in range(len(images)) for j in range(i + 1, len(images))]
    rep = Reporter(progress, cancel, total=len(todo))
    pairs, why = [], []
    for i, j in todo:
        try:
            m, _ = match_images(images[i], images[j], models[i], models[j], views=(i, j),
                                ratio=ratio, threshold_px=threshold, seed=seed, cancel=cancel)
            pairs.append(m)
        except SfmError as e:
            why.append(f"images {i} and {j}: {str(e).splitlines()[0]}")
        rep.step(f"images {i} and {j}")
    if not pairs:
        raise SfmError("no pair of images could be matched (" + "; ".join(why) + ")")
    return pairs


def tracks_from_pairs(pairs, min_views: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(view (M,), point (M,), pixel (M, 2)): the used matches of ``pairs`` (PairMatches of
    any views) joined into tracks — a pixel of a view matched in several pairs is one
    observation (pixels equal within 1e-3 px). A track with two different pixels in one
    view is dropped; points are numbered 0.. in order of first appearance."""
    keys: dict[tuple, int] = {}
    parent: list[int] = []
    obs: list[tuple[int, float, float]] = []

    def node(view, uv):
        k = (int(view), round(float(uv[0]), 3), round(float(uv[1]), 3))
        if k not in keys:
            keys[k] = len(parent)
            parent.append(len(parent))
            obs.append((int(view), float(uv[0]), float(uv[1])))
        return keys[k]

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for m in pairs:
        for a, b in zip(m.pixels_a[m.used()], m.pixels_b[m.used()]):
            ra, rb = root(node(m.views[0], a)), root(node(m.views[1], b))
            parent[max(ra, rb)] = min(ra, rb)
    return _tracks(np.array([root(i) for i in range(len(parent))], int), obs, min_views)


def _tracks(roots: np.ndarray, obs: list, min_views: int):
    view = np.array([o[0] for o in obs], int)
    pixel = np.array([o[1:] for o in obs], float).reshape(-1, 2)
    keep = np.zeros(len(obs), bool)
    for r in np.unique(roots):
        members = roots == r
        views = view[members]
        keep[members] = len(np.unique(views)) == len(views) >= min_views
    idx = np.flatnonzero(keep)
    first: dict[int, int] = {}
    point = np.array([first.setdefault(int(roots[i]), len(first)) for i in idx], int)
    return view[idx], point, pixel[idx]
