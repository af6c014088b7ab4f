"""Perspective views of central cameras: geometry, image quality against a true pinhole
rendering, straight lines, interpolated maps, orientation conventions, cache, dtypes."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from core.models import FisheyeModel, GenericModel, PinholeModel
from core.sim.cameras import make_camera
from core.sim.render import render_board
from core.synth import MapCache, PinholeView, SynthError, perspective_map, rotation_ypr
from core.synth.maps import camera_frame
from core.targets.targets import chessboard

BOARD = chessboard(9, 6, 1.0)


def _line_rms(corners: np.ndarray) -> float:
    """RMS distance (px) of chessboard corners (54, 2) to lines fitted to each row/column."""
    c = corners.reshape(6, 9, 2)
    dist = []
    for lines in (c, c.transpose(1, 0, 2)):
        for line in lines:
            m = line.mean(axis=0)
            normal = np.linalg.svd(line - m)[2][1]
            dist.append((line - m) @ normal)
    return float(np.sqrt(np.mean(np.concatenate(dist) ** 2)))


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    return float(10 * np.log10(255.0 ** 2 / np.mean((a.astype(float) - b.astype(float)) ** 2)))


@pytest.mark.parametrize("camera_type, yaw, pitch", [("fisheye", 40.0, 15.0),
                                                      ("hyperbolic", 80.0, 10.0)])
def test_view_matches_pinhole_rendering(camera_type, yaw, pitch):
    """A chessboard seen by a 200° fisheye / a catadioptric camera, synthesised into a
    pinhole view, equals the simulator's pinhole rendering of the same scene."""
    cam = make_camera(camera_type, image_size=(1280, 960))
    Rv = rotation_ypr(yaw, pitch, 0)
    Rb = Rv @ rotation_ypr(20, -15, 8)
    t = Rv @ np.array([0, 0, 10.0]) - Rb @ np.array([4.0, 2.5, 0])
    src, _, _ = render_board(cam, Rb, t, BOARD)
    view = PinholeView.make((400, 300), focal=170, yaw=yaw, pitch=pitch)
    pin = PinholeModel(fx=view.fx, fy=view.fy, cx=view.cx, cy=view.cy, image_size=view.size)
    ref, true_corners, _ = render_board(pin, view.rotation.T @ Rb, view.rotation.T @ t, BOARD)
    table = perspective_map(cam, view)
    syn = table.apply(src, "bilinear")
    assert table.valid.mean() > 0.85
    assert _psnr(syn[table.valid], ref[table.valid]) >= 30.0
    ok, corners = cv2.findChessboardCornersSB(syn, (9, 6), flags=cv2.CALIB_CB_ACCURACY)
    assert ok
    corners = corners.reshape(-1, 2)
    if np.linalg.norm(corners[0] - true_corners[0]) > np.linalg.norm(corners[-1] - true_corners[0]):
        corners = corners[::-1]
    assert np.abs(corners - true_corners).max() < 0.5          # the right place …
    assert _line_rms(corners) < 0.1                             # … and straight


@pytest.mark.parametrize("camera_type", ["fisheye", "parabolic", "pinhole"])
def test_view_rays_are_the_models_rays(camera_type):
    """Exact map (step 1): each output pixel's source pixel has the view pixel's ray."""
    cam = make_camera(camera_type, image_size=(640, 480), seed=1)
    view = PinholeView.make((160, 120), fov=60, yaw=20, pitch=-10, roll=7)
    table = perspective_map(cam, view, step=1, cache=None)
    v, u = np.nonzero(table.valid)
    src = np.column_stack([table.map_x[v, u], table.map_y[v, u]]).astype(float)
    _, d = cam.unproject(src)
    want = view.rays(u.astype(float), v.astype(float))
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", d, want), -1, 1))
    assert table.valid.mean() > 0.5
    assert np.degrees(ang).max() < 2e-4            # float32 map: ~1e-4 px


@pytest.mark.parametrize("fov", [60.0, 120.0, 150.0])
def test_interpolated_map_equals_exact(fov):
    """The default (coarse nodes + Catmull–Rom, refined where rough) map agrees with
    projecting every pixel to 0.01 px, with the same valid area."""
    cam = make_camera("fisheye", image_size=(1280, 960), seed=2)
    view = PinholeView.make((640, 360), fov=fov, yaw=30)
    exact = perspective_map(cam, view, step=1, cache=None)
    fast = perspective_map(cam, view, cache=None)
    assert (fast.valid == exact.valid).mean() > 0.9995
    both = fast.valid & exact.valid
    assert np.abs(fast.map_x - exact.map_x)[both].max() < 0.01
    assert np.abs(fast.map_y - exact.map_y)[both].max() < 0.01


def test_generic_model_view_by_search_matches_parametric():
    """A generic model of a fisheye (projection by search) gives the fisheye's map."""
    fe = make_camera("fisheye", image_size=(640, 480))   # principal point at the centre:
    # the generic model's camera frame (z = ray of the image centre) is the fisheye's
    uu, vv = np.meshgrid(np.arange(0, 640, 8.0), np.arange(0, 480, 8.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = fe.unproject(px)
    k = np.isfinite(d).all(axis=1)
    gen = GenericModel(px[k], o[k], d[k], image_size=(640, 480), kind="central",
                       center=np.zeros(3))
    view = PinholeView.make((320, 240), fov=100, yaw=-25)
    a = perspective_map(fe, view, step=1, cache=None)
    b = perspective_map(gen, view, cache=None)
    both = a.valid & b.valid
    assert both.sum() > 0.95 * a.valid.sum()
    assert np.abs(a.map_x - b.map_x)[both].max() < 0.02


def test_orientation_conventions_and_look_at():
    cam = FisheyeModel(fx=250, fy=250, cx=319.5, cy=239.5, image_size=(640, 480))
    def src_of_centre(view):
        t = perspective_map(cam, view, step=1, cache=None)
        return np.array([t.map_x[50, 50], t.map_y[50, 50]]), t

    right, _ = src_of_centre(PinholeView.make((101, 101), fov=40, yaw=30))
    up, _ = src_of_centre(PinholeView.make((101, 101), fov=40, pitch=30))
    assert right[0] > 319.5 + 100 and abs(right[1] - 239.5) < 1      # yaw > 0 looks right
    assert up[1] < 239.5 - 100 and abs(up[0] - 319.5) < 1            # pitch > 0 looks up
    target = (500.0, 120.0)
    hit, _ = src_of_centre(PinholeView.make((101, 101), fov=40, look_at=target, model=cam))
    assert np.allclose(hit, target, atol=1e-3)
    # roll turns the view's x axis toward its y axis: a point right of the centre in
    # the unrolled view moves down (larger v) in the model image
    t_roll = perspective_map(cam, PinholeView.make((101, 101), fov=40, roll=90), step=1, cache=None)
    assert t_roll.map_y[49, 90] > 239.5 + 50


def test_camera_frame_of_generic_model_in_grid_frame():
    """A generic central model posed in another frame: its centre and optical axis
    (the ray of the image centre) are recovered."""
    fe = make_camera("fisheye", image_size=(480, 360), seed=5)
    uu, vv = np.meshgrid(np.arange(0, 480, 6.0), np.arange(0, 360, 6.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    _, d = fe.unproject(px)
    k = np.isfinite(d).all(axis=1)
    Rg, c = rotation_ypr(30, -20, 10), np.array([1.0, -2.0, 5.0])
    gen = GenericModel(px[k], np.tile(c, (k.sum(), 1)), d[k] @ Rg.T, image_size=(480, 360),
                       kind="central", center=c)
    center, Rc = camera_frame(gen)
    assert np.allclose(center, c)
    _, d0 = fe.unproject(np.array([[239.5, 179.5]]))
    assert np.allclose(Rc[:, 2], Rg @ d0[0], atol=1e-6)
    assert np.allclose(Rc.T @ Rc, np.eye(3), atol=1e-12) and np.linalg.det(Rc) > 0
    assert Rc[:, 0] @ (Rg @ np.array([1.0, 0, 0])) > 0.99


def test_cache_and_errors():
    cam = PinholeModel(fx=300, fy=300, cx=159.5, cy=119.5, k1=-0.1, image_size=(320, 240))
    cache = MapCache(maxsize=2)
    v1, v2 = PinholeView.make((64, 48), fov=50), PinholeView.make((64, 48), fov=51)
    a = perspective_map(cam, v1, cache=cache)
    assert perspective_map(cam, v1, cache=cache) is a
    assert perspective_map(cam, PinholeView.make((64, 48), fov=50), cache=cache) is a
    b = perspective_map(cam, v2, cache=cache)
    assert b is not a and len(cache) == 2
    with pytest.raises(SynthError, match="exactly one of fov"):
        PinholeView.make((64, 48))
    with pytest.raises(SynthError, match=r"\(0, 180\)"):
        PinholeView.make((64, 48), fov=180)
    with pytest.raises(SynthError, match="noncentral"):
        perspective_map(make_camera("rig"), v1, cache=None)
    with pytest.raises(SynthError, match="interpolation"):
        a.apply(np.zeros((240, 320), np.uint8), interpolation="sinc")


@pytest.mark.parametrize("dtype, channels", [(np.uint8, 0), (np.uint16, 3), (np.float32, 0),
                                             (np.uint16, 4)])
@pytest.mark.parametrize("border", ["constant", "replicate", "reflect"])
def test_apply_keeps_dtype_channels_and_fills_unseen(dtype, channels, border):
    cam = FisheyeModel(fx=60, fy=60, cx=79.5, cy=59.5, image_size=(160, 120))
    rng = np.random.default_rng(0)
    shape = (120, 160) + ((channels,) if channels else ())
    hi = 65535 if dtype == np.uint16 else 255
    img = (rng.random(shape) * hi).astype(dtype)
    view = PinholeView.make((90, 60), fov=150)
    table = perspective_map(cam, view, cache=None)
    out = table.apply(img, "bicubic", border=border, border_value=7)
    assert out.dtype == img.dtype and out.shape == (60, 90) + shape[2:]
    assert (~table.valid).any() and table.valid.any()
    assert (out[~table.valid] == 7).all()
    nearest = table.apply(img, "nearest")
    v, u = np.nonzero(table.valid)
    src = (np.round(table.map_y[v, u]).astype(int).clip(0, 119),
           np.round(table.map_x[v, u]).astype(int).clip(0, 159))
    assert (nearest[v, u] == img[src]).mean() > 0.99
