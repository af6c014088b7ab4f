"""Real image sets (../shared/data, boards from each README): Raycal finds at least as
many boards as a plain OpenCV loop (findChessboardCorners + cornerSubPix) on the same
images. A subset per set keeps the test fast; benchmarks/detection.py runs them all."""
from pathlib import Path

import cv2
import pytest

from core.targets import detect_images, parse_target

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
