"""Correspondences between the two images of a pair: calibration boards or SIFT features.

    found = detect_board_pairs(img1, img2, ["chessboard:8x5:50mm", "chessboard:6x4:60mm"])
    found.pairs, found.planes, found.notes     # (N, 4) px, (N,) board index, one note a board
    pairs = match_sift(img1, img2)             # (M, 4) px, mutual ratio-test matches

Images are (H, W) grey or (H, W, 3) RGB uint8 arrays. A pair row is ``u1,v1,u2,v2``:
pixel (u1, v1) of image 1 ↔ (u2, v2) of image 2, origin at the centre of the
top-left pixel (OpenCV's keypoint convention too). Boards are found with
:func:`core.targets.detect_image` and matched by corner id, one plane label per
board, so the plane homography tools can use them. Both functions report
``progress(done, total, message)`` and honour ``cancel`` (:mod:`core.jobs`).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from core.errors import RaycalError
from core.features import FeatureError, sift_matches
from core.jobs import Reporter
from core.targets import detect_image, parse_target


class MatchingError(RaycalError):
    """No correspondence could be found (no board in both images, too few features)."""


@dataclass(frozen=True)
class BoardPairs:
    """Board corners found in both images: pairs (N, 4) px, planes (N,) int (the index of
    the board's spec), notes: one line per spec (corners found, or where it was missing)."""

    pairs: np.ndarray
    planes: np.ndarray
    notes: tuple[str, ...]


def gray(image: np.ndarray) -> np.ndarray:
    """(H, W) grey copy of an (H, W) grey or (H, W, 3) RGB image."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image.copy()


def mask_board(image: np.ndarray, pixels: np.ndarray, grow: float = 1.3) -> np.ndarray:
    """A copy of the grey image (H, W) with a found board's region filled with the image's
    median, so that a smaller board cannot be found inside it.

    pixels: (K, 2) px of the board's corners; the region is their convex hull scaled by
    ``grow`` about its mean vertex.
    """
    hull = cv2.convexHull(np.asarray(pixels, np.float32)).reshape(-1, 2)
    c = hull.mean(axis=0)
    grown = (c + grow * (hull - c)).round().astype(np.int32)
    out = image.copy()
    cv2.fillConvexPoly(out, grown, int(np.median(image)))
    return out


def detect_board_pairs(image1: np.ndarray, image2: np.ndarray, specs, progress=None,
                       cancel=None) -> BoardPairs:
    """Corners of each board (a ``core.targets`` spec string) matched by id in both images.

    Boards are searched in the order given; a board found in an image is masked
    (:func:`mask_board`) before the next spec is searched there. A board found in only
    one image is skipped with a note. Raises MatchingError when no board is in both.
    """
    specs = list(specs)
    targets = [parse_target(s) for s in specs]
    grays = [gray(image1), gray(image2)]
    rep = Reporter(progress, cancel, total=2 * len(targets))
    pairs, planes, notes = [], [], []
    for k, (spec, target) in enumerate(zip(specs, targets)):
        found = []
        for side in (0, 1):
            res = detect_image(grays[side], target, image_id=f"image{side + 1}")
            rep.step(f"{spec} in image {side + 1}: {res.detection}")
            ok = res.detection in ("ok", "partial") and len(res.pixels) > 0
            found.append(res if ok else None)
            if ok:
                grays[side] = mask_board(grays[side], res.pixels)
        if found[0] is None or found[1] is None:
            missing = " and ".join(f"image {s + 1}" for s in (0, 1) if found[s] is None)
            notes.append(f"{spec}: not found in {missing}")
            continue
        ids, i1, i2 = np.intersect1d(found[0].point_ids, found[1].point_ids, return_indices=True)
        pairs.append(np.hstack([found[0].pixels[i1], found[1].pixels[i2]]))
        planes.append(np.full(len(ids), k))
        notes.append(f"{spec}: {len(ids)} corners")
    if not pairs:
        raise MatchingError("no board was found in both images: " + "; ".join(notes))
    return BoardPairs(np.vstack(pairs), np.concatenate(planes), tuple(notes))


def match_sift(image1: np.ndarray, image2: np.ndarray, ratio: float = 0.75,
               n_features: int = 4000, progress=None, cancel=None) -> np.ndarray:
    """SIFT matches (M, 4) ``u1,v1,u2,v2`` px: Lowe's ratio test both ways, mutual best only
    (:func:`core.features.sift_matches`).

    ratio: a match is kept when its descriptor distance is below ``ratio`` times the
    second best's; n_features: SIFT keypoints kept per image. Raises MatchingError when
    an image has fewer than 2 features or no match survives.
    """
    try:
        src, dst, _ = sift_matches(gray(image1), gray(image2), ratio=ratio,
                                   n_features=n_features, progress=progress, cancel=cancel)
    except FeatureError as e:
        raise MatchingError(str(e)) from None
    return np.hstack([src, dst])
