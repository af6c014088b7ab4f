"""Correspondences of a pair from boards and from SIFT, on rendered images with known
truth: board corners land on their true pixels in both images, each board gets its own
plane (the bigger one masked before the smaller is searched), SIFT matches follow a
known shift, and an empty image is refused with the reason."""
from __future__ import annotations

import threading

import cv2
import numpy as np
import pytest

from core.epipolar.matching import (BoardPairs, MatchingError, detect_board_pairs, mask_board,
                                    match_sift)
from core.errors import RaycalError
from core.jobs import Cancelled
from core.models.pinhole import PinholeModel
from core.sim.render import BACKGROUND, facing_pose, render_board
from core.targets import detect_image, parse_target

BIG, SMALL = "chessboard:7x5:30mm", "chessboard:5x4:30mm"
CAMERA = PinholeModel(fx=420.0, fy=420.0, cx=319.5, cy=239.5, image_size=(640, 480))
SECOND_CENTRE = np.array([60.0, -20.0, 0.0])  # mm: camera 2, translated (no rotation)
# (spec, direction from camera 1, distance mm, tilt deg)
BOARDS = ((BIG, (-0.32, 0.0, 1.0), 700.0, (10.0, 15.0, 0.0)),
          (SMALL, (0.36, 0.05, 1.0), 650.0, (-10.0, -20.0, 5.0)))


@pytest.fixture(scope="module")
def scene():
    """Two rendered views (480, 640) uint8 of both boards and the true corners (N, 2) px of
    each board in each view (rows in board point order)."""
    layers = ([], [])
    truth = []
    for spec, direction, distance, tilt in BOARDS:
        board = parse_target(spec)
        R, t = facing_pose(board, direction, distance, tilt)
        corners = []
        for side, centre in enumerate((np.zeros(3), SECOND_CENTRE)):
            img, c, _ = render_board(CAMERA, R, t - centre, board, supersample=3)
            layers[side].append(img)
            corners.append(c)
        truth.append(corners)
    images = []
    for side in (0, 1):
        out = np.full(layers[side][0].shape, BACKGROUND, float)
        for img in layers[side]:
            out = np.where(img != int(BACKGROUND), img, out)
        images.append(cv2.GaussianBlur(out.astype(np.uint8), (0, 0), 0.6))
    return images, truth


def nearest(points: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index (M,) and distance (M,) px of the nearest of points (N, 2) to each of q (M, 2)."""
    d = np.linalg.norm(points[None, :, :] - q[:, None, :], axis=2)
    return d.argmin(axis=1), d.min(axis=1)


def test_board_corners_are_matched_by_id_one_plane_per_board(scene):
    (img1, img2), truth = scene
    rgb1 = np.repeat(img1[:, :, None], 3, axis=2)  # an RGB image works as well as a grey one
    found = detect_board_pairs(rgb1, img2, [BIG, SMALL])
    assert isinstance(found, BoardPairs)
    assert found.pairs.shape == (35 + 20, 4) and found.planes.tolist() == [0] * 35 + [1] * 20
    assert found.notes == (f"{BIG}: 35 corners", f"{SMALL}: 20 corners")
    for k, (c1, c2) in enumerate(truth):
        sel = found.pairs[found.planes == k]
        j, d1 = nearest(c1, sel[:, :2])
        assert len(set(j.tolist())) == len(sel) and d1.max() < 0.3
        # the match in image 2 is the same corner of the same board
        assert np.linalg.norm(sel[:, 2:] - c2[j], axis=1).max() < 0.3


def test_a_found_board_is_masked_so_a_smaller_spec_finds_the_other_board(scene):
    (img1, _), truth = scene
    small = parse_target(SMALL)
    assert detect_image(img1, small).detection == "ok"
    masked = mask_board(img1, truth[0][0])
    assert masked.shape == img1.shape and masked.dtype == np.uint8
    u, v = np.round(truth[0][0]).astype(int).T  # every corner of the big board is filled
    assert (masked[v, u] == np.median(img1)).all() and np.ptp(img1[v, u]) > 50
    res = detect_image(masked, small)
    _, d = nearest(truth[1][0], res.pixels)
    assert res.detection == "ok" and d.max() < 0.3
    np.testing.assert_array_equal(img1[:20, :20], masked[:20, :20])  # far from the board


def test_a_board_missing_from_one_image_is_skipped_with_a_note(scene):
    (img1, img2), truth = scene
    steps = []
    found = detect_board_pairs(img1, mask_board(img2, truth[1][1]), [BIG, SMALL],
                               progress=lambda d, t, m: steps.append((d, t)))
    assert found.notes == (f"{BIG}: 35 corners", f"{SMALL}: not found in image 2")
    assert len(found.pairs) == 35 and (found.planes == 0).all()
    assert steps == [(1, 4), (2, 4), (3, 4), (4, 4)]


def test_no_board_in_both_images_is_refused_with_the_reason():
    blank = np.full((90, 120), int(BACKGROUND), np.uint8)
    with pytest.raises(MatchingError) as e:
        detect_board_pairs(blank, blank, [SMALL])
    assert str(e.value) == f"no board was found in both images: {SMALL}: not found in image 1 and image 2"
    assert isinstance(e.value, RaycalError)


def textured(seed: int, shape=(330, 460)) -> np.ndarray:
    """Smooth random texture (H, W) uint8: many distinct SIFT features."""
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.uniform(0, 255, shape), (0, 0), 2.0)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def test_sift_matches_follow_a_known_shift():
    big = textured(5)
    img1, img2 = big[:300, :400], big[4:304, 7:407]  # image 2 pixel (u, v) = image 1 (u+7, v+4)
    pairs = match_sift(img1, img2)
    assert pairs.shape[1] == 4 and len(pairs) > 200
    err = np.linalg.norm(pairs[:, :2] - pairs[:, 2:] - (7.0, 4.0), axis=1)
    assert np.median(err) < 0.05 and np.mean(err < 1.0) > 0.98


def test_sift_refuses_featureless_images_and_honours_cancel():
    flat = np.full((120, 160), 90, np.uint8)
    with pytest.raises(MatchingError, match="too few SIFT features"):
        match_sift(flat, flat)
    stop = threading.Event()
    stop.set()
    with pytest.raises(Cancelled):
        match_sift(textured(1)[:200, :200], textured(2)[:200, :200], cancel=stop)
