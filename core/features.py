"""SIFT feature matches between two grey images: the one implementation every package uses.

    src, dst, conf = sift_matches(grey_a, grey_b, ratio=0.75)   # (M, 2), (M, 2), (M,)

OpenCV's SIFT keypoints of both images and their two nearest descriptors each way
(brute force, L2); a match passes Lowe's ratio test (best / second-best distance below
``ratio``) from a to b and from b to a, and is the best match both ways (mutual).
confidence = 1 − best / second-best distance from a to b, in (1 − ratio, 1]. Pixels are
OpenCV's keypoint positions (origin at the centre of the top-left pixel, the project's
convention). Callers turn :class:`FeatureError` into their own domain error.
"""
from __future__ import annotations

import cv2
import numpy as np

from core.errors import RaycalError
from core.jobs import Reporter


class FeatureError(RaycalError):
    """Too few features, no match both ways, or a bad option."""


def _ratio_matches(matcher, query: np.ndarray, train: np.ndarray, ratio: float) -> dict:
    """{query index: (train index, confidence)} of the descriptors (n, 128) passing the ratio test."""
    out = {}
    for m in matcher.knnMatch(query, train, k=2):
        if len(m) == 2 and m[0].distance < ratio * m[1].distance:
            out[m[0].queryIdx] = (m[0].trainIdx, 1.0 - m[0].distance / max(m[1].distance, 1e-12))
    return out


def sift_matches(grey_a: np.ndarray, grey_b: np.ndarray, *, ratio: float = 0.75,
                 n_features: int = 4000, progress=None, cancel=None):
    """(src (M, 2) px in a, dst (M, 2) px in b, confidence (M,)) of two (H, W) uint8 images:
    mutual ratio-test SIFT matches (module docstring); n_features: keypoints kept per
    image; progress / cancel as :mod:`core.jobs`. FeatureError when ratio is not in (0, 1),
    an image has fewer than 2 features, or no match survives."""
    if not 0 < ratio < 1:
        raise FeatureError(f"the ratio-test threshold must be in (0, 1), got {ratio}")
    rep = Reporter(progress, cancel, total=3)
    sift = cv2.SIFT_create(nfeatures=int(n_features))
    (ka, da), (kb, db) = (sift.detectAndCompute(x, None) for x in (grey_a, grey_b))
    rep.step(f"{len(ka)} and {len(kb)} SIFT features")
    if da is None or db is None or len(ka) < 2 or len(kb) < 2:
        raise FeatureError("too few SIFT features in one of the images")
    matcher = cv2.BFMatcher(cv2.NORM_L2)
    forward = _ratio_matches(matcher, da, db, ratio)
    rep.step(f"{len(forward)} ratio-test matches")
    backward = _ratio_matches(matcher, db, da, ratio)
    keep = [(i, j, c) for i, (j, c) in forward.items() if backward.get(j, (None,))[0] == i]
    rep.step(f"{len(keep)} mutual matches")
    if not keep:
        raise FeatureError("no SIFT feature matches both ways between the two images")
    src = np.array([ka[i].pt for i, _, _ in keep], float)
    dst = np.array([kb[j].pt for _, j, _ in keep], float)
    return src, dst, np.array([c for _, _, c in keep], float)
