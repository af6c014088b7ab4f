"""Real image sets (../shared/data, boards from each README): Raycal finds at least as
many boards as a plain OpenCV loop (findChessboardCorners + cornerSubPix) on the same
images, and its corners calibrate no worse than those of findChessboardCornersSB.
A subset per set keeps the test fast; benchmarks/detection.py runs them all."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from core.targets import canonical_grid, detect_images, parse_target

DATA = Path(__file__).resolve().parents[3] / "shared" / "data"
if not DATA.is_dir():
    DATA = Path("/work/shared/data")
SETS = {  # folder: (board inner corners, images in this test, minimum Raycal finds)
    "ccalib_omnidir_catadioptric": ((9, 6), 4, 4),
    "ocamcalib_fisheye190": ((7, 6), 4, 4),
    "ocamcalib_kaidan_catadioptric": ((11, 7), 4, 4),
    "ocamcalib_ladybug_wide": ((8, 5), 4, 4),
    "ocamcalib_mei_catadioptric": ((8, 6), 2, 2),
    "ros_fisheye_mono_8x6": ((8, 6), 4, 4),
    "urban_fisheye1": ((8, 6), 4, 4),
    "urban_fisheye2": ((8, 6), 4, 4),
}


def plain_opencv_count(paths, size) -> int:
    n = 0
    for p in paths:
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        ok, c = cv2.findChessboardCorners(
            g, size, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if ok:
            cv2.cornerSubPix(g, c, (5, 5), (-1, -1),
                             (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01))
            n += 1
    return n


def subset(folder: str, k: int) -> list[Path]:
    files = sorted((DATA / folder / "images").iterdir())
    step = max(1, len(files) // k)
    return files[::step][:k]


@pytest.fixture(scope="module")
def detected():
    """Raycal on the subset of every set (serial: the parallel path is tested elsewhere)."""
    out = {}
    for folder, ((c, r), k, _) in SETS.items():
        paths = subset(folder, k)
        ms = detect_images(paths, parse_target(f"chessboard:{c}x{r}:1"), workers=1)
        out[folder] = (paths, ms)
    return out


@pytest.mark.slow
@pytest.mark.skipif(not DATA.is_dir(), reason="shared real data not present")
@pytest.mark.parametrize("folder", list(SETS))
def test_raycal_finds_at_least_what_opencv_finds(detected, folder):
    (c, r), k, minimum = SETS[folder]
    paths, ms = detected[folder]
    found = [im for im in ms.images.values() if im.detection == "ok"]
    assert len(found) >= plain_opencv_count(paths, (c, r))
    assert len(found) >= minimum
    for im in found:
        assert len(im) == c * r and im.quality["coverage"] > 0.005


def fisheye_rms(corner_sets, X, size) -> float:
    """In-sample RMS px of OpenCV's fisheye calibration (RECOMPUTE_EXTRINSIC | FIX_SKEW):
    OpenCV's own start, else an equidistant guess (focal = height / π, image centre)."""
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    w, h = size
    K0 = np.array([[h / np.pi, 0, (w - 1) / 2], [0, h / np.pi, (h - 1) / 2], [0, 0, 1]])
    for K, extra in ((np.eye(3), 0), (K0, cv2.fisheye.CALIB_USE_INTRINSIC_GUESS)):
        try:
            return cv2.fisheye.calibrate([X.reshape(-1, 1, 3)] * len(corner_sets),
                                         [q.reshape(-1, 1, 2) for q in corner_sets], size, K,
                                         np.zeros(4), flags=flags | extra)[0]
        except cv2.error:
            continue
    raise AssertionError("OpenCV's fisheye calibration failed from both starts")


@pytest.mark.skipif(not DATA.is_dir(), reason="shared real data not present")
def test_corners_calibrate_at_least_as_well_as_opencv_sb():
    """The same fisheye calibration fits Raycal's corners no worse than those of
    findChessboardCornersSB (EXHAUSTIVE | ACCURACY), on the images both find."""
    folder = "ros_fisheye_mono_8x6"
    (c, r), _, _ = SETS[folder]
    paths = subset(folder, 24)
    board = parse_target(f"chessboard:{c}x{r}:1")
    ms = detect_images(paths, board, workers=1)
    ours, sb = [], []
    for p in paths:
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        ok, corners = cv2.findChessboardCornersSB(
            g, (c, r), flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
        im = ms[p.name]
        if ok and im.detection == "ok":
            ours.append(im.pixels)
            sb.append(canonical_grid(g, corners.reshape(r, c, 2).astype(float)).reshape(-1, 2))
    assert len(ours) >= 15
    size = ms.image_size
    assert fisheye_rms(ours, board.points, size) <= fisheye_rms(sb, board.points, size)


@pytest.mark.slow
@pytest.mark.skipif(not DATA.is_dir(), reason="shared real data not present")
def test_catadioptric_corners_calibrate_better_than_sb():
    """On the catadioptric set where gradient-orthogonality corners lost to SB's (0.401
    against 0.379 px), Raycal's fisheye model fits Raycal's corners better than SB's, on
    the images both find (measured 0.320 against 0.379 px)."""
    from core.calib.compare import calibrate
    from core.matches import ImageMatches, MatchSet

    folder = "ocamcalib_mei_catadioptric"
    (c, r), _, _ = SETS[folder]
    paths = subset(folder, 10)
    board = parse_target(f"chessboard:{c}x{r}:1")
    ms = detect_images(paths, board, workers=1)
    ours, sb = MatchSet(target=board.spec, image_size=ms.image_size), \
        MatchSet(target=board.spec, image_size=ms.image_size)
    for p in paths:
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        ok, corners = cv2.findChessboardCornersSB(
            g, (c, r), flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
        im = ms[p.name]
        if ok and im.detection == "ok":
            ours.add_image(im.copy())
            px = canonical_grid(g, corners.reshape(r, c, 2).astype(float)).reshape(-1, 2)
            sb.add_image(ImageMatches.new(p.name, px, board.ids.copy(), board.points))
    assert len(ours.images) >= 8
    rms = {k: calibrate(m, "fisheye").rms_px() for k, m in (("ours", ours), ("sb", sb))}
    assert rms["ours"] < 0.95 * rms["sb"], rms
