"""Matches between two frames: dense optical flow (DIS) and features (SIFT), checked
forward–backward, each with a confidence.

Synopsis::

    from core.selfcal.matching import dis_matches, sift_matches, two_way_flow, flow_at
    m = dis_matches(img_a, img_b, step=8)      # Matches(src (N, 2), dst (N, 2), confidence (N,))
    m = sift_matches(img_a, img_b)             # SIFT + Lowe's ratio test + mutual check
    f_ab, f_ba = two_way_flow(img_a, img_b)    # dense flows (H, W, 2), px
    q = p + flow_at(f_ab, p)                   # (N, 2); NaN outside the image

**Dense.** OpenCV's DIS optical flow, preset "medium" run down to the finest pyramid
scale (full resolution: on textured simulator images its median error is ≈ 0.05 px,
against ≈ 0.1 px at the preset's default half-resolution finest scale), from a to b and
from b to a. A grid pixel p (pitch ``step``) of a is kept when it is in the valid area
(:func:`valid_area`: not dark, locally textured), its match q = p + f_ab(p) lies in the
image and the round trip returns within ``fb_tol`` px: ``|q + f_ba(q) − p| < fb_tol``.
Confidence = 1 / (1 + (fb / (fb_tol / 2))²) × 1 / (1 + (r / 3r₀)⁴), with fb the
round-trip error and r the patch residual: the mean |a − b warped by the flow| over
DIS's 8 × 8 patch, r₀ its median over the kept matches (at least 1 grey level). The
round-trip error ranks good matches (on simulated scenes its rank correlation with the
true error is 0.35–0.55); the residual, which does not (it follows the local contrast),
only marks the gross misfits, several times the typical residual.

**Features.** :func:`core.features.sift_matches`: SIFT keypoints of both images, two
nearest neighbours each way; a match passes Lowe's ratio test (best / second-best
descriptor distance < ``ratio``) both ways and is the best match both ways (mutual). Confidence = 1 −
best / second-best distance.

Pixels follow the project convention (origin at the centre of the top-left pixel).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from core import features

from .errors import SelfCalibrationError

DIS_PATCH = 8


@dataclass(frozen=True)
class Matches:
    """Matched pixels: src (N, 2) in the first image, dst (N, 2) in the second,
    confidence (N,) in (0, 1], higher is better."""

    src: np.ndarray
    dst: np.ndarray
    confidence: np.ndarray

    def __post_init__(self):
        n = len(self.src)
        if np.shape(self.src) != (n, 2) or np.shape(self.dst) != (n, 2) or np.shape(self.confidence) != (n,):
            raise SelfCalibrationError(f"matches need src, dst (N, 2) and confidence (N,), got "
                                       f"{np.shape(self.src)}, {np.shape(self.dst)}, {np.shape(self.confidence)}")

    def __len__(self) -> int:
        return len(self.src)


def as_grey(img) -> np.ndarray:
    """(H, W) uint8 of a grey (H, W) or BGR (H, W, 3) image; anything else is refused."""
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a[..., :3].astype(np.uint8), cv2.COLOR_BGR2GRAY)
    if a.ndim != 2 or min(a.shape) < 16:
        raise SelfCalibrationError(f"an image must be grey (H, W) or BGR (H, W, 3), at least 16 px a side, "
                                   f"got shape {a.shape}")
    if a.dtype != np.uint8:
        a = np.clip(a, 0, 255).astype(np.uint8)
    return a


def check_pair(img_a, img_b) -> tuple[np.ndarray, np.ndarray]:
    """Both images as grey uint8 (H, W); they must have the same size."""
    a, b = as_grey(img_a), as_grey(img_b)
    if a.shape != b.shape:
        raise SelfCalibrationError(f"images differ in size: {a.shape[::-1]} and {b.shape[::-1]}")
    return a, b


def valid_area(img: np.ndarray, dark: float = 8.0, min_contrast: float = 2.0, margin: int = 0) -> np.ndarray:
    """(H, W) bool: pixels brighter than ``dark`` (not outside a lens's image circle),
    ``margin`` px away from any dark pixel, whose 9 × 9 neighbourhood has a standard
    deviation of at least ``min_contrast`` grey levels (texture to match)."""
    a = img.astype(np.float32)
    bright = (a > dark).astype(np.uint8)
    if margin > 0:
        bright = cv2.erode(bright, np.ones((2 * margin + 1,) * 2, np.uint8), borderType=cv2.BORDER_REPLICATE)
    mean = cv2.blur(a, (9, 9))
    var = cv2.blur(a * a, (9, 9)) - mean * mean
    return bright.astype(bool) & (var >= min_contrast ** 2)


def two_way_flow(img_a, img_b, finest_scale: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """DIS optical flow a → b and b → a: (H, W, 2) float32 each, px (du, dv).
    finest_scale: the finest pyramid level DIS refines (0: full resolution; 1: the
    "medium" preset's own, half resolution)."""
    a, b = check_pair(img_a, img_b)
    if finest_scale not in (0, 1, 2, 3):
        raise SelfCalibrationError(f"finest_scale must be 0 … 3, got {finest_scale}")
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    dis.setFinestScale(int(finest_scale))
    return dis.calc(a, b, None), dis.calc(b, a, None)


def flow_at(flow: np.ndarray, px: np.ndarray) -> np.ndarray:
    """Bilinear samples (N, 2) of a flow or any (H, W, C) field at pixels (N, 2); NaN
    outside the image or where px is NaN."""
    p = np.asarray(px, np.float32).reshape(-1, 2)
    bad = ~np.isfinite(p).all(axis=1)
    p = np.where(bad[:, None], -10.0, p)
    out = np.empty((len(p), flow.shape[2]), np.float64)
    for s in range(0, len(p), 30000):                       # remap: < 32767 columns
        chunk = p[s:s + 30000]
        out[s:s + len(chunk)] = cv2.remap(flow, chunk[None, :, 0], chunk[None, :, 1], cv2.INTER_LINEAR,
                                          borderMode=cv2.BORDER_CONSTANT,
                                          borderValue=(np.nan,) * 4).reshape(len(chunk), -1)
    out[bad] = np.nan
    return out


def grid_pixels(shape, step: float, mask: np.ndarray | None = None) -> np.ndarray:
    """Pixels (N, 2) of a grid of pitch ``step`` px over an image of shape (H, W, ...),
    inside ``mask`` (H, W) bool when given."""
    if not (np.isfinite(step) and 1.0 <= step <= max(shape[:2])):
        raise SelfCalibrationError(f"the grid step must be in [1, {max(shape[:2])}] px, got {step}")
    h, w = shape[:2]
    u, v = np.meshgrid(np.arange(step / 2, w, step), np.arange(step / 2, h, step))
    p = np.column_stack([u.ravel(), v.ravel()])
    if mask is not None:
        p = p[mask[np.rint(p[:, 1]).astype(int).clip(0, h - 1), np.rint(p[:, 0]).astype(int).clip(0, w - 1)]]
    return p


def patch_residual(a: np.ndarray, b: np.ndarray, f_ab: np.ndarray) -> np.ndarray:
    """(H, W) mean |a − b warped by f_ab| over DIS's patch, grey levels."""
    h, w = a.shape
    gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    warped = cv2.remap(b.astype(np.float32), gx + f_ab[..., 0], gy + f_ab[..., 1], cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE)
    return cv2.blur(np.abs(a.astype(np.float32) - warped), (DIS_PATCH, DIS_PATCH))


def fb_matches(a: np.ndarray, f_ab: np.ndarray, f_ba: np.ndarray, p: np.ndarray, fb_tol: float,
               residual: np.ndarray | None = None) -> Matches:
    """The forward–backward consistent matches of pixels p (N, 2) of a through the flows
    (see the module docstring for the confidence; residual (H, W) optional)."""
    q = p + flow_at(f_ab, p)
    fb = np.linalg.norm(q + flow_at(f_ba, q) - p, axis=1)
    h, w = a.shape[:2]
    ok = (fb < fb_tol) & (q[:, 0] >= -0.5) & (q[:, 0] <= w - 0.5) & (q[:, 1] >= -0.5) & (q[:, 1] <= h - 0.5)
    conf = 1.0 / (1.0 + (fb[ok] / (0.5 * fb_tol)) ** 2)
    if residual is not None:
        r = flow_at(residual[..., None], p[ok])[:, 0]
        r0 = max(float(np.nanmedian(r)) if len(r) else 1.0, 1.0)
        conf = conf / (1.0 + (np.nan_to_num(r, nan=np.inf) / (3.0 * r0)) ** 4)
    return Matches(p[ok], q[ok], conf)


def dis_matches(img_a, img_b, *, step: float = 8.0, fb_tol: float = 0.5, mask: np.ndarray | None = None,
                flows: tuple[np.ndarray, np.ndarray] | None = None, min_matches: int = 50) -> Matches:
    """Dense DIS matches from a to b on a grid of pitch ``step`` px, forward–backward
    checked (``fb_tol`` px), with confidences. mask: (H, W) bool where a may be matched
    (default :func:`valid_area` of a). flows: precomputed :func:`two_way_flow`.
    Fewer than ``min_matches`` matches → SelfCalibrationError."""
    a, b = check_pair(img_a, img_b)
    if not (np.isfinite(fb_tol) and fb_tol > 0):
        raise SelfCalibrationError(f"fb_tol must be a positive number of pixels, got {fb_tol}")
    f_ab, f_ba = two_way_flow(a, b) if flows is None else flows
    m = fb_matches(a, f_ab, f_ba, grid_pixels(a.shape, step, valid_area(a) if mask is None else mask),
                   fb_tol, patch_residual(a, b, f_ab))
    if len(m) < min_matches:
        raise SelfCalibrationError(f"dense matching found too few consistent matches ({len(m)}): "
                                   "no texture, or the motion is too large")
    return m


def sift_matches(img_a, img_b, *, ratio: float = 0.75, max_features: int = 8000,
                 min_matches: int = 8) -> Matches:
    """SIFT matches from a to b passing Lowe's ratio test both ways and the mutual check
    (:func:`core.features.sift_matches`); confidence = 1 − best / second-best distance.
    Fewer than ``min_matches`` → SelfCalibrationError."""
    a, b = check_pair(img_a, img_b)
    if not 0 < ratio < 1:
        raise SelfCalibrationError(f"the ratio-test threshold must be in (0, 1), got {ratio}")
    try:
        src, dst, conf = features.sift_matches(a, b, ratio=ratio, n_features=max_features)
    except features.FeatureError as e:
        raise SelfCalibrationError(f"SIFT: {e}: no texture, or the images do not overlap") from None
    if len(src) < min_matches:
        raise SelfCalibrationError(f"SIFT found too few consistent matches ({len(src)}): no texture, "
                                   "or the images do not overlap")
    return Matches(src, dst, conf)
