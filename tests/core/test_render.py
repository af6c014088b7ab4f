"""The board renderer: true corners, texture placement, non-central rays, image effects."""
from dataclasses import dataclass

import numpy as np
import pytest

from core.models import FisheyeModel, PinholeModel
from core.models.base import CameraModel
from core.sim.render import (BACKGROUND, BLACK, OUTSIDE, WHITE, direction, facing_pose,
                             render_board)
from core.targets import parse_target

PIN = PinholeModel(fx=400, fy=410, cx=159.5, cy=119.5, image_size=(320, 240))
BOARD = parse_target("chessboard:5x4:10mm")


@dataclass(frozen=True)
class Shifted(CameraModel):
    """A non-central stand-in: the pinhole's rays, every origin moved by ``c``."""

    base: PinholeModel
    c: tuple
    kind = "noncentral"

    @property
    def image_size(self):
        return self.base.image_size

    def unproject(self, pixels):
        o, d = self.base.unproject(pixels)
        return o + np.asarray(self.c, float), d

    def project(self, points):
        return self.base.project(np.asarray(points, float) - np.asarray(self.c, float))

    def to_dict(self):
        return {}

    @classmethod
    def from_dict(cls, d):
        return cls(PIN, (0, 0, 0))


def pose(d=300.0, tilt=(10, -15, 5)):
    return facing_pose(BOARD, direction(0, 0), d, tilt)


def test_corners_are_the_projections_and_the_texture_is_placed_there():
    R, t = pose()
    img, corners, ids = render_board(PIN, R, t, BOARD)
    assert img.shape == (240, 320) and img.dtype == np.uint8
    np.testing.assert_array_equal(ids, BOARD.ids)
    np.testing.assert_allclose(corners, PIN.project(BOARD.points @ R.T + t), atol=1e-9)
    # centres of squares (i, j): black when i + j is even (square 0 between corners 0,1,5,6)
    s = BOARD.square
    for i, j in [(0, 0), (1, 0), (0, 1), (3, 2), (-1, -1), (4, 3)]:
        X = np.array([(i + 0.5) * s, (j + 0.5) * s, 0.0])
        u, v = PIN.project(R @ X + t)[0]
        val = float(img[int(round(v)), int(round(u))])
        assert val == pytest.approx(BLACK if (i + j) % 2 == 0 else WHITE, abs=2)
    assert img[0, 0] == BACKGROUND


def test_partly_visible_board_has_nan_corners():
    R, t = pose()
    img, corners, _ = render_board(PIN, R, t + np.array([120.0, 0, 0]), BOARD)
    vis = np.isfinite(corners).all(axis=1)
    assert 0 < vis.sum() < len(BOARD)
    assert np.isnan(corners[~vis]).all()


def test_non_central_camera_uses_ray_origins():
    """A camera whose rays start at c sees the board at t as a centred one sees it at t - c."""
    R, t = pose()
    c = np.array([12.0, -7.0, 30.0])
    img_nc, corners_nc, _ = render_board(Shifted(PIN, tuple(c)), R, t, BOARD)
    img_c, corners_c, _ = render_board(PIN, R, t - c, BOARD)
    np.testing.assert_allclose(corners_nc, corners_c, atol=1e-9)
    diff = np.abs(img_nc.astype(int) - img_c.astype(int))
    assert diff.max() <= 1
    img_plain, _, _ = render_board(PIN, R, t, BOARD)
    assert np.abs(img_plain.astype(int) - img_nc.astype(int)).max() > 100


def test_outside_the_fisheye_image_circle_is_black():
    cam = FisheyeModel(fx=100, fy=100, cx=159.5, cy=119.5, theta_max=np.radians(60),
                       image_size=(320, 240))
    R, t = pose(200.0)
    img, corners, _ = render_board(cam, R, t, BOARD)
    # f θmax = 105 px: (0, 0) and (10, 119) are outside, (60, 119) at r = 99.5 inside
    assert img[0, 0] == OUTSIDE and img[119, 10] == OUTSIDE and img[119, 60] == BACKGROUND
    assert np.isfinite(corners).all()


def test_supersampling_integrates_pixel_area():
    """An edge through a pixel's middle gives a mid grey only when the pixel is sampled."""
    R, t = pose(300.0, (0, 0, 0))
    coarse, _, _ = render_board(PIN, R, t, BOARD, supersample=1)
    fine, _, _ = render_board(PIN, R, t, BOARD, supersample=4)
    mid = (fine > BLACK + 20) & (fine < WHITE - 20)
    assert mid.sum() > 2 * ((coarse > BLACK + 20) & (coarse < WHITE - 20) &
                            (coarse != BACKGROUND)).sum()


def test_effects_blur_vignetting_noise():
    R, t = pose()
    clean, _, _ = render_board(PIN, R, t, BOARD)
    blurred, _, _ = render_board(PIN, R, t, BOARD, blur_sigma=2.0)
    assert np.abs(np.diff(blurred.astype(float), axis=1)).max() < \
        0.6 * np.abs(np.diff(clean.astype(float), axis=1)).max()
    vig, _, _ = render_board(PIN, R, t, BOARD, vignetting=0.5)
    assert vig[0, 0] == pytest.approx(BACKGROUND * 0.5, abs=1) and vig[120, 160] == clean[120, 160]
    n1, _, _ = render_board(PIN, R, t, BOARD, noise_sigma=3.0, seed=7)
    n2, _, _ = render_board(PIN, R, t, BOARD, noise_sigma=3.0, seed=7)
    np.testing.assert_array_equal(n1, n2)
    assert (n1.astype(float) - clean).std() == pytest.approx(3.0, rel=0.1)


def test_unrenderable_target(tmp_path):
    f = tmp_path / "t.csv"
    f.write_text("point_id,X,Y,Z\n0,0,0,0\n1,1,0,5\n")
    with pytest.raises(ValueError, match="only chessboards, ChArUco boards and circle grids"):
        render_board(PIN, np.eye(3), np.array([0, 0, 100.0]), parse_target(f"points:{f}"))


@pytest.mark.parametrize("spec", ["circles:5x4:10mm", "acircles:4x5:8mm"])
def test_circle_grid_discs_sit_on_the_target_points(spec):
    board = parse_target(spec)
    R, t = facing_pose(board, direction(0, 0), 300, (5, 5, 0))
    img, corners, _ = render_board(PIN, R, t, board)
    centres = img[np.round(corners[:, 1]).astype(int), np.round(corners[:, 0]).astype(int)]
    assert (centres == BLACK).all()
    between = PIN.project(R @ (0.5 * (board.points[0] + board.points[1])) + t)[0]
    assert img[int(round(between[1])), int(round(between[0]))] == WHITE
