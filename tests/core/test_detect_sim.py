"""Detection on simulator renders with known corners: pinhole, fisheye beyond 180°, catadioptric
(the unified model, and a ray-traced spherical mirror: a non-central camera).

Guards: corner accuracy (median < 0.1 px, 95th percentile < 0.3 px on noise-free
renders), detection of fully visible boards (≥ 90 %), the corner labelling
convention (ids match the true corners, mirrored optics included), ChArUco
partial views, and the rectified-view fallback on a board near a 220° fisheye rim.
"""
import numpy as np
import pytest

from core.matches import FLAG_UNSTABLE
from core.models import FisheyeModel
from core.sim import make_camera
from core.sim.render import board_corners, direction, facing_pose, render_board
from core.targets import DetectOptions, detect_image, parse_target

CAMERAS = {
    # name: (camera from the simulator, polar-angle range of the board centre (deg),
    #        distance range (board units: 0.25 per square))
    "pinhole": (make_camera("pinhole", (640, 480), seed=1), (0, 20), (4.0, 7.0)),
    "fisheye200": (make_camera("fisheye", (640, 480), seed=1, fov_deg=200), (0, 98), (2.0, 4.5)),
    "catadioptric": (make_camera("parabolic", (640, 480), seed=1), (40, 108), (2.0, 4.5)),
}
BOARD = "chessboard:9x6:0.25"


def visible_views(cam, angles, dists, board, n, seed, margin=6, blur=0.0, noise=0.0):
    """n renders (image, true corners) with the whole board inside the image, blurred by
    a Gaussian of ``blur`` px and with noise of ``noise`` grey levels."""
    rng = np.random.default_rng(seed)
    w, h = cam.image_size
    out = []
    while len(out) < n:
        R, t = facing_pose(board, direction(rng.uniform(*angles), rng.uniform(0, 360)),
                           rng.uniform(*dists), rng.uniform(-35, 35, 3))
        tc = board_corners(cam, R, t, board)       # cheap visibility test first
        if (np.isnan(tc).any() or tc.min() < margin or tc[:, 0].max() > w - 1 - margin
                or tc[:, 1].max() > h - 1 - margin):
            continue
        img, tc, _ = render_board(cam, R, t, board, blur_sigma=blur, noise_sigma=noise,
                                  seed=1000 * seed + len(out))
        out.append((img, tc))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("camera", list(CAMERAS))
def test_chessboard_corner_accuracy_and_rate(camera):
    cam, angles, dists = CAMERAS[camera]
    board = parse_target(BOARD)
    views = visible_views(cam, angles, dists, board, 12, seed=11)
    errors, found = [], 0
    for img, tc in views:
        im = detect_image(img, board)
        if im.detection != "ok":
            continue
        found += 1
        np.testing.assert_array_equal(im.point_ids, board.ids)
        errors.append(np.linalg.norm(im.pixels - tc[im.point_ids], axis=1))
    e = np.concatenate(errors)
    assert found >= 0.9 * len(views)
    assert np.median(e) < 0.1
    assert np.percentile(e, 95) < 0.3


def test_charuco_ids_and_partial_view():
    cam = CAMERAS["pinhole"][0]
    board = parse_target("charuco:8x11:30mm:22mm:DICT_5X5_100")
    R, t = facing_pose(board, direction(0, 0), 500 * 0.9, (15, -10, 5))
    img, tc, _ = render_board(cam, R, t, board)
    im = detect_image(img, board)
    assert im.detection == "ok" and len(im) == len(board) == 70
    e = np.linalg.norm(im.pixels - tc[im.point_ids], axis=1)
    assert np.median(e) < 0.1 and np.percentile(e, 95) < 0.3
    np.testing.assert_allclose(im.points, board.points[im.point_ids])
    # shift the board so part of it leaves the image: a partial view with correct ids
    img, tc, _ = render_board(cam, R, t + R @ np.array([200.0, 0, 0]), board)
    im = detect_image(img, board)
    visible = np.isfinite(tc).all(axis=1).sum()
    assert im.detection == "partial" and 20 <= len(im) <= visible < 70
    e = np.linalg.norm(im.pixels - tc[im.point_ids], axis=1)
    assert np.median(e) < 0.1 and e.max() < 1.0


@pytest.mark.parametrize("spec", ["chessboard:9x6:20mm", "chessboard:8x5:20mm"])
def test_mirrored_optics_keep_labels_consistent(spec):
    """A mirror flips the image; with ``mirrored`` the labels still follow the target.

    (Boards with C + R odd: their colours fix the labels; an 8x6 board looks the same
    after a half turn, so its labels are fixed only up to that turn.)"""
    cam = CAMERAS["pinhole"][0]
    board = parse_target(spec)
    R, t = facing_pose(board, direction(0, 0), 420 * 0.9, (10, 20, 30))
    img, tc, _ = render_board(cam, R, t, board)
    flipped = np.ascontiguousarray(img[:, ::-1])
    tc_flipped = tc.copy()
    tc_flipped[:, 0] = img.shape[1] - 1 - tc[:, 0]
    for image, truth, mirrored in ((img, tc, False), (flipped, tc_flipped, True)):
        im = detect_image(image, board, DetectOptions(mirrored=mirrored))
        assert im.detection == "ok"
        e = np.linalg.norm(im.pixels - truth[im.point_ids], axis=1)
        assert np.percentile(e, 95) < 0.3


@pytest.mark.slow
def test_rectified_views_rescue_board_near_fisheye_rim():
    cam = FisheyeModel(fx=150, fy=150, cx=319.5, cy=319.5, theta_max=np.radians(110),
                       image_size=(640, 640))
    board = parse_target("chessboard:9x6:25mm")
    R, t = facing_pose(board, direction(92, 54), 202, (-10, 38, 7))
    img, tc, _ = render_board(cam, R, t, board)
    assert np.isfinite(tc).all()
    plain = detect_image(img, board, DetectOptions(rectify=False))
    assert plain.detection == "no target"
    im = detect_image(img, board)
    assert im.detection == "ok" and im.quality["method"].startswith("rectified")
    e = np.linalg.norm(im.pixels - tc[im.point_ids], axis=1)
    assert np.median(e) < 0.15


@pytest.mark.parametrize("spec", ["circles:7x5:15mm", "acircles:4x11:10mm"])
def test_circle_grids(spec):
    cam = CAMERAS["pinhole"][0]
    board = parse_target(spec)
    R, t = facing_pose(board, direction(5, 30), 450 * 0.9, (20, -15, 10))
    img, tc, _ = render_board(cam, R, t, board)
    im = detect_image(img, board)
    assert im.detection == "ok" and len(im) == len(board)
    # a circle grid looks the same after a half turn: compare up to that symmetry
    e = min(np.linalg.norm(im.pixels - tc[im.point_ids], axis=1),
            np.linalg.norm(im.pixels[::-1] - tc[im.point_ids], axis=1), key=np.median)
    assert np.median(e) < 0.2 and e.max() < 0.5


@pytest.mark.parametrize("pose", [((159, 147), 2.9, (-28, 15, 2)), ((175, 261), 2.9, (-13, -20, 28)),
                                  ((122, 42), 3.1, (17, 7, 25))])
def test_spherical_mirror_non_central(pose):
    """A real mirror flips the image: with ``mirrored`` the ids match the truth exactly."""
    cam = make_camera("spherical", (640, 480), seed=1)
    assert cam.kind != "central"
    board = parse_target(BOARD)
    (theta, phi), dist, tilt = pose
    R, t = facing_pose(board, direction(theta, phi), dist, tilt)
    img, tc, _ = render_board(cam, R, t, board)
    im = detect_image(img, board, DetectOptions(mirrored=True, rectify=False))
    assert im.detection == "ok"
    e = np.linalg.norm(im.pixels - tc[im.point_ids], axis=1)
    assert np.median(e) < 0.1 and np.percentile(e, 95) < 0.3


def test_one_and_two_workers_give_identical_results():
    """The worker processes (one OpenCV and one BLAS thread each) return what the
    calling process computes: corners, sigmas, flags, statuses and quality figures."""
    from core.targets import detect_images
    board = parse_target(BOARD)
    imgs = []
    for k, camera in enumerate(("fisheye200", "catadioptric")):
        cam, angles, dists = CAMERAS[camera]
        for img, _ in visible_views(cam, angles, dists, board, 2, seed=30 + k):
            noisy = img.astype(float) + np.random.default_rng(k).normal(0, 3, img.shape)
            imgs.append(np.clip(noisy, 0, 255).astype(np.uint8))
    imgs.append(np.full((480, 640), 128, np.uint8))          # no target
    one = detect_images(imgs, board, DetectOptions(rectify=False), workers=1)
    two = detect_images(imgs, board, DetectOptions(rectify=False), workers=2)
    assert one.ids() == two.ids()
    assert sum(im.detection == "ok" for im in one.images.values()) >= 3
    for a, b in zip(one.images.values(), two.images.values()):
        assert (a.detection, a.reason) == (b.detection, b.reason)
        np.testing.assert_array_equal(a.pixels, b.pixels)
        np.testing.assert_array_equal(a.sigma_px, b.sigma_px)
        np.testing.assert_array_equal(a.point_flags, b.point_flags)
        qa, qb = ({k: v for k, v in q.items() if k != "time_s"} for q in (a.quality, b.quality))
        assert qa.keys() == qb.keys()
        np.testing.assert_array_equal([qa[k] for k in qa if k != "method"],
                                      [qb[k] for k in qa if k != "method"])


def test_big_squares_on_a_fisheye_have_no_radial_bias():
    """Squares of 25-40 px near the rim of a 190° fisheye: the edges through a corner
    curve, which a homography cannot undo (it biased the corners ~0.1 px outwards);
    the local maps' quadratic terms do."""
    cam = make_camera("fisheye", (1032, 778), seed=1, fov_deg=190)
    board = parse_target(BOARD)
    centre = np.array([(1032 - 1) / 2, (778 - 1) / 2])
    radial, err = [], []
    for img, tc in visible_views(cam, (20, 80), (1.3, 2.2), board, 3, 5, blur=1.5, noise=2.0):
        im = detect_image(img, board)
        assert im.detection == "ok" and not (im.point_flags & FLAG_UNSTABLE).any()
        d = im.pixels - tc
        r = (tc - centre) / np.linalg.norm(tc - centre, axis=1, keepdims=True)
        radial.append(np.sum(d * r, 1))
        err.append(np.linalg.norm(d, axis=1))
    assert abs(np.mean(np.concatenate(radial))) < 0.03
    assert np.sqrt(np.mean(np.concatenate(err) ** 2)) < 0.08


def test_blurred_catadioptric_corners_are_right_or_flagged():
    """Small, strongly curved squares on a blurred catadioptric render (a corner used to
    run 30 px unflagged): every corner left unflagged is within 1 px of the truth, and
    few are flagged."""
    cam, angles, dists = CAMERAS["catadioptric"]
    board = parse_target(BOARD)
    n_flag, n = 0, 0
    for img, tc in visible_views(cam, angles, dists, board, 6, 21, blur=1.5):
        im = detect_image(img, board)
        if im.detection != "ok":
            continue
        bad = (im.point_flags & FLAG_UNSTABLE) != 0
        err = np.linalg.norm(im.pixels - tc, axis=1)
        assert err[~bad].max() < 1.0, err[~bad].max()
        n_flag, n = n_flag + bad.sum(), n + len(bad)
    assert n >= 4 * len(board) and n_flag <= 0.02 * n
