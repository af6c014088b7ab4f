"""Bad input never stops a run: every image gets a status and a reason; parallel runs,
progress and cancellation behave as core.jobs says."""
import threading

import cv2
import numpy as np
import pytest

from core.jobs import Cancelled
from core.matches import REJECTED
from core.models import PinholeModel
from core.sim.render import direction, facing_pose, render_board
from core.targets import DetectOptions, detect_image, detect_images, parse_target, summary
from core.targets.chessboard import edge_width

BOARD = parse_target("chessboard:9x6:25mm")
CAM = PinholeModel(fx=500, fy=500, cx=319.5, cy=239.5, image_size=(640, 480))


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("imgs")
    R, t = facing_pose(BOARD, direction(0, 0), 450, (15, -10, 0))
    img, tc, _ = render_board(CAM, R, t, BOARD)
    cv2.imwrite(str(d / "good.png"), img)
    cv2.imwrite(str(d / "good.jpg"), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    data = (d / "good.jpg").read_bytes()
    (d / "truncated.jpg").write_bytes(data[: len(data) // 2])
    (d / "text.png").write_text("this is not an image\n")
    (d / "empty.png").write_bytes(b"")
    cv2.imwrite(str(d / "one.png"), np.zeros((1, 1), np.uint8))
    cv2.imwrite(str(d / "blank.png"), np.full((480, 640), 128, np.uint8))
    return d, tc


@pytest.mark.parametrize("name, status, reason", [
    ("text.png", "unreadable", "not an image OpenCV can decode"),
    ("truncated.jpg", "unreadable", "truncated JPEG"),
    ("empty.png", "unreadable", "empty file"),
    ("missing.png", "unreadable", "file not found"),
    ("one.png", "too small", "1x1 px, too small"),
    ("blank.png", "no target", "no 9x6 chessboard found"),
])
def test_each_bad_image_gets_status_and_reason(files, name, status, reason):
    d, _ = files
    im = detect_image(d / name, BOARD)
    assert im.detection == status and reason in im.reason
    assert len(im) == 0 and im.status == REJECTED and im.path == str(d / name)


def test_wrong_board_size_is_no_target(files):
    d, _ = files
    im = detect_image(d / "good.png", parse_target("chessboard:7x5:25mm"),
                      DetectOptions(rectify=False))
    assert im.detection == "no target" and "7x5" in im.reason


def test_good_image_quality_figures(files):
    d, tc = files
    im = detect_image(d / "good.png", BOARD)
    q = im.quality
    assert im.detection == "ok" and q["n_points"] == 54 and q["method"] == "classic"
    hull = cv2.contourArea(cv2.convexHull(tc.astype(np.float32)))
    assert q["coverage"] == pytest.approx(hull / (640 * 480), rel=0.01)
    assert q["refine_rms_px"] < 0.3
    assert q["width"] == 640 and q["height"] == 480
    assert im.point_flags.dtype == np.uint8 and not im.point_flags.any()
    assert np.median(np.linalg.norm(im.pixels - tc, axis=1)) < 0.1


def test_blur_shows_in_edge_width(files):
    d, _ = files
    sharp = cv2.imread(str(d / "good.png"), cv2.IMREAD_GRAYSCALE)
    blurred = cv2.GaussianBlur(sharp, (0, 0), 2.5)
    a, b = detect_image(sharp, BOARD), detect_image(blurred, BOARD)
    assert b.detection == "ok"
    wa, wb = (edge_width(g, BOARD.pattern_size, im.pixels) for g, im in ((sharp, a), (blurred, b)))
    assert 0 < wa < 4 and wb > wa + 1
    assert np.isnan(edge_width(sharp, BOARD.pattern_size, a.pixels[:-1]))   # not the whole grid


def test_parallel_run_mixed_inputs_in_order(files):
    d, _ = files
    names = ["good.png", "text.png", "truncated.jpg", "empty.png", "one.png", "good.jpg"]
    calls = []
    ms = detect_images([d / n for n in names], BOARD, DetectOptions(rectify=False),
                       progress=lambda *a: calls.append(a), workers=2)
    assert ms.ids() == names and ms.target == BOARD.spec and ms.image_size == (640, 480)
    assert summary(ms) == {"ok": 2, "unreadable": 3, "too small": 1}
    assert [c[0] for c in calls] == list(range(1, 7)) and all(c[1] == 6 for c in calls)
    serial = detect_images([d / n for n in names], BOARD, DetectOptions(rectify=False), workers=1)
    for a, b in zip(ms.images.values(), serial.images.values()):
        np.testing.assert_array_equal(a.pixels, b.pixels)
        assert (a.detection, a.reason) == (b.detection, b.reason)


def test_the_strategies_one_at_a_time_give_the_whole_search(files):
    """A pool runs a chessboard's strategies as separate tasks: a stage that finds the
    board answers as the whole search does; one that does not answers None with the
    decoded image and its time, and the later stages on that image answer alike."""
    from core.targets.detect import _detect_staged, stages_for
    d, _ = files
    opts = DetectOptions(rectify=False)
    assert stages_for(BOARD, opts, (480, 640)) == ("classic", "sb", "upscaled")
    assert stages_for(BOARD, DetectOptions(), (1024, 1280)) == (
        "classic", "full", "sb", "upscaled", "rectified")
    assert stages_for(BOARD, DetectOptions(fallbacks=False), (480, 640)) == ("classic",)
    good = _detect_staged(d / "good.png", BOARD, opts, None, "classic")
    np.testing.assert_array_equal(good.image.pixels,
                                  detect_image(d / "good.png", BOARD, opts).pixels)
    assert good.gray is None and good.seconds > 0
    first = _detect_staged(d / "blank.png", BOARD, opts, None, "classic")
    assert first.image is None and first.gray.shape == (480, 640) and first.seconds > 0
    for stage in ("sb", "upscaled", "rectified"):
        later = _detect_staged(d / "blank.png", BOARD, opts, None, stage, first.gray)
        assert later.image is None and later.gray is None      # not decoded again
    whole = detect_image(d / "blank.png", BOARD, opts)
    assert (whole.detection, whole.reason) == ("no target", "no 9x6 chessboard found")
    bad = _detect_staged(d / "text.png", BOARD, opts, None, "sb")
    assert bad.image.detection == "unreadable"


@pytest.mark.parametrize("workers", [1, 2])
def test_cancel_stops_the_run(files, workers):
    d, _ = files
    stop = threading.Event()

    def progress(done, total, msg):
        if done == 1:
            stop.set()
    with pytest.raises(Cancelled):
        detect_images([d / "good.png"] * 1 + [d / "blank.png"] * 5, BOARD,
                      DetectOptions(rectify=False), progress=progress, cancel=stop,
                      workers=workers, image_ids=[f"i{k}" for k in range(6)])


def test_point_target_cannot_be_detected(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("point_id,X,Y,Z\n0,0,0,0\n1,1,0,0\n")
    with pytest.raises(ValueError, match="no image detector"):
        detect_images([tmp_path / "x.png"], parse_target(f"points:{f}"))


def test_started_workers_serve_the_next_run(files):
    """start_workers() spawns the pool ahead; a run with as many workers reuses it."""
    from core.targets import detect as det
    from core.targets import start_workers
    d, _ = files
    start_workers(2)
    pool = det._POOL["ex"]
    ms = detect_images([d / "good.png", d / "blank.png"], BOARD, DetectOptions(rectify=False),
                       workers=2)
    assert det._POOL["ex"] is pool
    assert summary(ms) == {"ok": 1, "no target": 1}
    start_workers(1)                                         # one worker: nothing to start
    assert det._POOL["ex"] is pool
