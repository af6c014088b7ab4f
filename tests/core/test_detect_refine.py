"""Corner refinement in locally rectified patches (core.targets.refine): the local
homographies are exact for a projective grid; corners started up to 2 px off (the
classic finder's tail) converge to the truth on pinhole and beyond-180° fisheye renders,
blurred and noisy; the per-corner sigma tracks the image noise; an edge is unstable."""
import cv2
import numpy as np
import pytest

from core.matches import FLAG_UNSTABLE
from core.sim import make_camera
from core.sim.render import board_corners, direction, facing_pose, render_board
from core.targets import detect_image, parse_target
from core.targets.refine import SIGMA_FLOOR, local_maps, refine_grid

BOARD = parse_target("chessboard:9x6:0.25")
CAMERAS = {
    "pinhole": (make_camera("pinhole", (640, 480), seed=1), 10.0, 5.0),
    "fisheye200": (make_camera("fisheye", (640, 480), seed=1, fov_deg=200), 70.0, 3.0),
}


def render(camera, noise=0.0, blur=0.0, seed=3):
    """(image, true corners (R, C, 2) px) of a tilted board fully in view."""
    cam, theta, dist = CAMERAS[camera]
    R, t = facing_pose(BOARD, direction(theta, 30.0), dist, (20.0, -15.0, 10.0))
    tc = board_corners(cam, R, t, BOARD)
    assert np.isfinite(tc).all()
    img = render_board(cam, R, t, BOARD, blur_sigma=blur, noise_sigma=noise, seed=seed)[0]
    return img, tc.reshape(BOARD.rows, BOARD.cols, 2)


def _map_points(num, den, x, y):
    """Image points of a rational map: numerators num (2, 6), denominator den (3,) over
    the terms x, y, 1, x², xy, y² (den: x, y, 1)."""
    m = np.stack([x, y, np.ones_like(x), x * x, x * y, y * y], -1)
    return (m @ num.T) / (m[:, :3] @ den)[:, None]


@pytest.mark.parametrize("curved", [False, True])
def test_local_maps_are_exact_on_a_projective_and_a_curved_grid(curved):
    """A homography (and, with ``curved``, quadratic numerator terms, as a lens's
    distortion bends the square edges) is reproduced exactly by every corner's map."""
    num = np.array([[30.0, 4.0, 100.0, 0.0, 0.0, 0.0], [-3.0, 25.0, 80.0, 0.0, 0.0, 0.0]])
    if curved:
        num[:, 3:] = [[0.4, -0.2, 0.3], [-0.3, 0.25, 0.5]]
    den = np.array([1e-3, 2e-3, 1.0])
    r, c = np.mgrid[0:5, 0:7]
    px = _map_points(num, den, c.ravel().astype(float), r.ravel().astype(float))
    M = local_maps(px, 5, 7)
    for k in (0, 9, 34):           # a grid corner, an inner corner, the last corner
        x0, y0 = k % 7, k // 7
        for dx, dy in ((0, 0), (0.5, -0.25), (-1, 1)):
            m = np.array([dx, dy, 1.0, dx * dx, dx * dy, dy * dy])
            q = M[k] @ m
            p = _map_points(num, den, np.array([x0 + dx]), np.array([y0 + dy]))[0]
            np.testing.assert_allclose(q[:2] / q[2], p, atol=1e-6)


@pytest.mark.parametrize("camera", list(CAMERAS))
@pytest.mark.parametrize("noise,blur", [(0.0, 0.0), (4.0, 0.0), (2.0, 1.5)])
def test_far_starting_points_converge(camera, noise, blur):
    img, tc = render(camera, noise, blur)
    rng = np.random.default_rng(0)
    start = tc + rng.uniform(-2.0, 2.0, tc.shape)       # classic corners can be 2-4 px off
    ref = refine_grid(img, start)
    err = np.linalg.norm(ref.pixels - tc.reshape(-1, 2), axis=1)
    assert np.sqrt(np.mean(err ** 2)) < 0.12, err.max()
    assert err.max() < 0.4
    assert not ref.unstable.any()
    assert ref.pixels.shape == (54, 2) and ref.sigma_px.shape == (54,)


def test_sigma_grows_with_noise_and_predicts_the_error():
    sig, err = {}, {}
    for noise in (0.0, 8.0):
        img, tc = render("pinhole", noise)
        ref = refine_grid(img, tc + 0.5)
        sig[noise] = np.median(ref.sigma_px)
        err[noise] = np.sqrt(np.mean(np.sum((ref.pixels - tc.reshape(-1, 2)) ** 2, 1) / 2))
    noise_part = {k: np.sqrt(max(v ** 2 - SIGMA_FLOOR ** 2, 0.0)) for k, v in sig.items()}
    assert noise_part[8.0] > 3.0 * noise_part[0.0]   # the floor is the same in both
    assert 0.3 < err[8.0] / sig[8.0] < 3.0        # an honest standard error, per axis


def test_a_corner_on_a_plain_edge_is_unstable():
    img = np.full((200, 200), 200, np.uint8)
    img[:, 100:] = 40                                  # a vertical edge, no corners
    r, c = np.mgrid[0:3, 0:3]
    grid = np.stack([70.0 + 30 * c, 70.0 + 30 * r], -1)
    ref = refine_grid(img, grid)
    assert ref.unstable[4]                             # the centre one sits on the edge


def test_detect_image_stores_sigma_and_flags():
    img, tc = render("fisheye200", noise=2.0)
    im = detect_image(img, BOARD)
    assert im.detection == "ok"
    assert np.isfinite(im.sigma_px).all() and (im.sigma_px > 0).all()
    assert np.median(im.sigma_px) < 0.1
    assert not (im.point_flags & FLAG_UNSTABLE).any() and im.quality["n_unstable"] == 0
    err = np.linalg.norm(im.pixels - tc.reshape(-1, 2), axis=1)
    assert np.sqrt(np.mean(err ** 2)) < 0.12


def test_charuco_keeps_unknown_sigma():
    board = parse_target("charuco:7x5:4cm:3cm:DICT_4X4_50")
    img = board.board().generateImage((700, 500), marginSize=20)
    im = detect_image(cv2.GaussianBlur(img, (0, 0), 1.0), board)
    assert im.detection in ("ok", "partial")
    assert np.isnan(im.sigma_px).all() and len(im.sigma_px) == len(im)


@pytest.mark.parametrize("camera", list(CAMERAS))
def test_a_runaway_corner_is_restarted_and_spares_its_neighbours(camera):
    """One start half a square off along the diagonal (a square's centre) runs away; it
    is restarted at its neighbours' prediction and converges to the truth unflagged, and
    its 8 neighbours, whose first maps it enters, converge too."""
    img, tc = render(camera, 2.0, 0.5)
    start = tc.copy()
    r, c = 2, 4
    start[r, c] = 0.5 * (tc[r, c] + tc[r + 1, c + 1])
    ref = refine_grid(img, start)
    k = r * BOARD.cols + c
    err = np.linalg.norm(ref.pixels - tc.reshape(-1, 2), axis=1).reshape(tc.shape[:2])
    assert not ref.unstable[k] and err[r, c] < 0.15, err[r, c]
    near = np.zeros(tc.shape[:2], bool)
    near[r - 1:r + 2, c - 1:c + 2] = True
    near[r, c] = False
    assert err[near].max() < 0.3, err[near]
    assert not ref.unstable.reshape(tc.shape[:2])[near].any()


@pytest.mark.parametrize("camera", list(CAMERAS))
def test_a_corner_drawn_off_the_board_is_flagged_and_spares_the_rest(camera):
    """A strong X-junction painted half a square diagonally outside the board's first
    corner, reaching within 0.1 square of it: that corner is flagged unstable or pulled
    less than 0.6 px (the point-symmetry fit weighs its whole window; measured 0.40-0.47
    px), and the rest of the board (its maps refitted) has no flags and stays accurate."""
    img, tc = render(camera, 2.0, 0.5)
    p0, p1, p2 = tc[0, 0], tc[0, 1], tc[1, 0]
    sq = min(np.linalg.norm(p1 - p0), np.linalg.norm(p2 - p0))
    at = p0 - 0.5 * ((p1 - p0) + (p2 - p0))
    yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
    disc = np.hypot(xx - at[0], yy - at[1]) < 0.6 * sq
    img = img.copy()
    img[disc] = np.where((xx - at[0] > 0) ^ (yy - at[1] > 0), 30, 220)[disc]
    ref = refine_grid(cv2.GaussianBlur(img, (0, 0), 1.0), tc)
    err = np.linalg.norm(ref.pixels - tc.reshape(-1, 2), axis=1)
    assert ref.unstable[0] or err[0] < 0.6
    assert not ref.unstable[1:].any()
    assert err[1:].max() < 0.3


@pytest.mark.parametrize("camera", list(CAMERAS))
def test_the_screened_runaway_check_gives_the_full_checks_result(camera, monkeypatch):
    """The leave-one-out check skipped where the polynomial prediction clears every corner
    (refine._loo_predictor) gives the same corners and flags as the check always run: far
    starts, a corner started on a square's centre, and one started a square off."""
    from core.targets import refine
    img, tc = render(camera, 2.0, 0.5)
    rng = np.random.default_rng(7)
    starts = [tc + rng.uniform(-2.0, 2.0, tc.shape), tc.copy(), tc.copy()]
    starts[1][2, 4] = 0.5 * (tc[2, 4] + tc[3, 5])
    starts[2][3, 0] = tc[3, 1]                    # the finder's corner a square off
    screened = [refine_grid(img, s) for s in starts]
    monkeypatch.setattr(refine, "_loo_predictor", lambda rows, cols: None)
    for s, a in zip(starts, screened):
        b = refine_grid(img, s)
        np.testing.assert_array_equal(a.pixels, b.pixels)
        np.testing.assert_array_equal(a.unstable, b.unstable)
    err = np.linalg.norm(screened[2].pixels - tc.reshape(-1, 2), axis=1)
    assert err[3 * BOARD.cols] < 0.3 or screened[2].unstable[3 * BOARD.cols]


def test_a_clean_board_has_no_flags():
    for camera in CAMERAS:
        img, tc = render(camera)
        assert not refine_grid(img, tc + 0.3).unstable.any()



def test_leave_one_out_maps_with_skipped_corners_are_least_squares_fits():
    """local_maps with some corners skipped and every corner left out of its own map (the
    runaway check's prediction; no cached normal matrices there) equals the direct
    least-squares fit of the remaining neighbours: on an exactly projective grid, every
    map reproduces the grid, skipped corners and the left-out corner included."""
    num = np.array([[30.0, 4.0, 100.0, 0.4, -0.2, 0.3], [-3.0, 25.0, 80.0, -0.3, 0.25, 0.5]])
    den = np.array([1e-3, 2e-3, 1.0])
    r, c = np.mgrid[0:6, 0:8]
    px = _map_points(num, den, c.ravel().astype(float), r.ravel().astype(float))
    skip = np.zeros(48, bool)
    skip[[9, 20, 21]] = True
    noisy = px.copy()
    noisy[skip] += 7.0                                 # skipped corners must not matter
    M = local_maps(noisy, 6, 8, skip=skip, own=False)
    for k in (0, 9, 20, 27, 47):
        x0, y0 = k % 8, k // 8
        for dx, dy in ((0, 0), (1, 0), (-0.5, 0.5)):
            q = M[k] @ np.array([dx, dy, 1.0, dx * dx, dx * dy, dy * dy])
            p = _map_points(num, den, np.array([x0 + dx]), np.array([y0 + dy]))[0]
            np.testing.assert_allclose(q[:2] / q[2], p, atol=1e-6)


def test_a_large_image_is_searched_at_half_resolution_and_refined_at_full(monkeypatch):
    """An image of at least HALF_RES_MIN px is first searched on every other pixel; the
    corners found there, mapped to the full image (pixel i of the half image is pixel
    2i), land on the true corners after cornerSubPix and the patch refinement."""
    from core.targets import detect as det

    cam = make_camera("pinhole", (1280, 960), seed=1)
    R, t = facing_pose(BOARD, direction(10.0, 30.0), 4.0, (20.0, -15.0, 10.0))
    img = render_board(cam, R, t, BOARD, blur_sigma=1.0, noise_sigma=2.0, seed=3)[0]
    tc = board_corners(cam, R, t, BOARD)
    sizes = []
    find = det.find_chessboard

    def spy(gray, *a, **k):
        sizes.append(gray.shape)
        return find(gray, *a, **k)

    monkeypatch.setattr(det, "find_chessboard", spy)
    ids, px, method = det._detect_chessboard(img, BOARD, det.DetectOptions())
    assert sizes == [(480, 640)] and method == "classic"
    start_err = np.linalg.norm(px - tc[ids], axis=1)
    assert np.median(start_err) < 0.3, start_err        # cornerSubPix of the mapped corners
    im = detect_image(img, BOARD)
    err = np.linalg.norm(im.pixels - tc[im.point_ids], axis=1)
    assert im.detection == "ok" and np.sqrt(np.mean(err ** 2)) < 0.1, err.max()
