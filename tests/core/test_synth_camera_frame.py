"""The camera frame of a generic model, whatever the frame of its reference board.

A generic calibration is in its reference grid's frame ("grid:0"), which may be turned
any way — and, with planar grids, be the mirror image of the camera (the camera put on
the other side of the board). A virtual view at yaw = pitch = roll = 0 must still look
along the image-centre ray (or the mean viewing direction when the centre is not
calibrated) with image-up up and image-right right.
"""
from __future__ import annotations

import numpy as np
import pytest

from core.geometry import rotation_about
from core.models import GenericModel
from core.sim import make_camera
from core.synth import PinholeView
from core.synth.maps import camera_frame
from core.synth.perspective import perspective_map

W, H = 640, 480
FLIP = np.diag([1.0, 1.0, -1.0])  # the mirror through the board plane


def generic(board: np.ndarray, keep=None) -> GenericModel:
    """A pinhole camera's rays on an 8 px grid, in a board frame turned by ``board``."""
    cam = make_camera("pinhole", image_size=(W, H))
    uu, vv = np.meshgrid(np.arange(0, W, 8.0), np.arange(0, H, 8.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    if keep is not None:
        px = px[keep(px)]
    o, d = cam.unproject(px)
    c = np.array([10.0, -5.0, 40.0])
    return GenericModel(pixels=px, origins=o @ board.T + c, directions=d @ board.T,
                        image_size=(W, H), kind="central", center=c)


def source_of(model, row, col, fov=60):
    t = perspective_map(model, PinholeView.make((161, 121), fov=fov), cache=None)
    assert t.valid[row, col]
    return np.array([t.map_x[row, col], t.map_y[row, col]])


@pytest.mark.parametrize("board", [rotation_about([0.3, 1.0, 0.2], 2.4),
                                   rotation_about([0.3, 1.0, 0.2], 2.4) @ FLIP],
                         ids=["turned", "turned-and-mirrored"])
def test_the_view_at_zero_looks_along_the_centre_ray_upright(board):
    m = generic(board)
    centre = source_of(m, 60, 80)
    assert np.linalg.norm(centre - [(W - 1) / 2, (H - 1) / 2]) < 3.0
    up, right = source_of(m, 20, 80), source_of(m, 60, 140)
    assert up[1] < centre[1] - 50 and abs(up[0] - centre[0]) < 3.0       # image-up is up
    assert right[0] > centre[0] + 50 and abs(right[1] - centre[1]) < 3.0  # and right is right
    _c, R = camera_frame(m)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.sign(np.linalg.det(R)) == np.sign(np.linalg.det(board))


def test_an_uncalibrated_centre_takes_the_mean_viewing_direction():
    board = rotation_about([1.0, 0.2, 0.0], 2.0) @ FLIP
    m = generic(board, keep=lambda p: (p[:, 0] > 400) & (p[:, 1] > 280))  # lower right only
    _c, R = camera_frame(m)
    _o, d = m.unproject(m.pixels)
    mean = d.mean(axis=0) / np.linalg.norm(d.mean(axis=0))
    assert R[:, 2] @ mean > 0.9999
    centre = source_of(m, 60, 80)
    assert centre[0] > 400 and centre[1] > 280  # looks at the calibrated part
    up, right = source_of(m, 40, 80, fov=20), source_of(m, 60, 100, fov=20)
    c20 = source_of(m, 60, 80, fov=20)
    assert up[1] < c20[1] - 5 and right[0] > c20[0] + 5
