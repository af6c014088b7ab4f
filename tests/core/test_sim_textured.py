"""The textured-scene simulator: its images agree with its ground-truth matches."""
import cv2
import numpy as np
import pytest

from core.errors import RaycalError
from core.geometry import rotation_about
from core.sim import make_camera
from core.sim.textured import (Motion, Pose, SceneError, TexturedScene, cast, plane_translation_resample,
                               render_sequence, rotation_resample, true_matches, true_rays)

SIZE = (160, 120)
WIDE = (320, 240)          # wide-angle photometric checks: 160 × 120 is too coarse for them
CENTRAL = ("pinhole", "fisheye", "parabolic", "hyperbolic")
SCENE = TexturedScene(seed=3)


def _grid(size, step=7.0, margin=4.0):
    u, v = np.meshgrid(np.arange(margin, size[0] - margin, step), np.arange(margin, size[1] - margin, step))
    return np.column_stack([u.ravel(), v.ravel()])


def _photometric(img_i, img_j, p, q):
    """Median |I_i(p) − I_j(q)| (bilinear) over the finite matches."""
    ok = np.isfinite(q).all(axis=1)
    a = cv2.remap(img_i.astype(np.float32), p[ok, :1].astype(np.float32), p[ok, 1:].astype(np.float32),
                  cv2.INTER_LINEAR)
    b = cv2.remap(img_j.astype(np.float32), q[ok, :1].astype(np.float32), q[ok, 1:].astype(np.float32),
                  cv2.INTER_LINEAR)
    return float(np.median(np.abs(a - b)))


@pytest.mark.parametrize("kind", CENTRAL)
def test_rotation_matches_are_the_rotated_rays(kind):
    cam = make_camera(kind, SIZE, seed=2)
    m = Motion.rotation((0.3, -0.2, 1.0), np.radians(4))
    p = _grid(SIZE)
    q = true_matches(cam, SCENE, m.pose(0), m.pose(2), p)
    _, d = cam.unproject(p)
    expect = cam.project(d @ rotation_about(m.axis, 2 * m.angle))      # R_j^T R_i d, R_i = I
    expect[~cam.in_image(expect)] = np.nan
    assert np.array_equal(np.isnan(q[:, 0]), np.isnan(expect[:, 0]))
    ok = np.isfinite(q[:, 0])
    assert ok.mean() > 0.3
    assert np.abs(q[ok] - expect[ok]).max() < 1e-6


@pytest.mark.parametrize("kind", CENTRAL)
@pytest.mark.parametrize("motion", [Motion.rotation((0.2, 1.0, 0.1), np.radians(3)),
                                    Motion.translation((1.0, 0.3, 0.5), 0.3),
                                    Motion("general", axis=(0, 0, 1), angle=0.05, direction=(0, 1, 0), step=0.2)])
def test_images_agree_with_the_ground_truth(kind, motion):
    cam = make_camera(kind, WIDE, seed=1)
    seq = render_sequence(cam, SCENE, motion, 2)
    assert seq.images.shape == (2, WIDE[1], WIDE[0]) and seq.images.dtype == np.uint8
    p = _grid(WIDE, 11.0)
    q = seq.matches(0, 1, p)
    assert np.isfinite(q).all(axis=1).mean() > 0.3
    good = _photometric(seq.images[0], seq.images[1], p, q)
    off = _photometric(seq.images[0], seq.images[1], p, q + [1.5, -1.0])
    assert good < 3.5 and off > 5 * good


def test_translation_matches_lie_on_epipolar_planes():
    cam = make_camera("fisheye", SIZE, seed=4)
    m = Motion.translation((0.4, -0.2, 1.0), 0.5)
    p = _grid(SIZE, 5.0)
    q = true_matches(cam, SCENE, m.pose(0), m.pose(1), p)
    ok = np.isfinite(q).all(axis=1)
    assert ok.mean() > 0.3
    di, dj = true_rays(cam, m.pose(0), p[ok]), true_rays(cam, m.pose(1), q[ok])
    t = np.asarray(m.direction)
    assert np.abs(np.einsum("ij,ij->i", np.cross(di, dj), np.broadcast_to(t, di.shape))).max() < 1e-9
    assert np.median(np.linalg.norm(q[ok] - p[ok], axis=1)) > 0.5     # it did move


def test_every_direction_hits_a_wall_from_anywhere_inside():
    rng = np.random.default_rng(0)
    d = rng.standard_normal((20000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = rng.uniform(-2, 2, (20000, 3)) + SCENE.centre
    X, wall = cast(SCENE, o, d)
    assert (wall >= 0).all() and np.isfinite(X).all()
    assert (np.einsum("ij,ij->i", X - o, d) > 0).all()


def test_a_fisheye_beyond_180_degrees_sees_texture_everywhere_in_its_circle():
    cam = make_camera("fisheye", SIZE, fov_deg=210)
    img = render_sequence(cam, SCENE, Motion.rotation((0, 0, 1), 0.0), 1).images[0]
    inside = np.isfinite(cam.unproject(_grid(SIZE, 1.0, 1.0))[1][:, 0]).reshape(SIZE[1] - 2, SIZE[0] - 2)
    inner = cv2.erode(inside.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    sub = img[1:-1, 1:-1]
    assert sub[inner].std() > 15 and (sub[inner] > 0).mean() > 0.999
    outer = cv2.erode((~inside).astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert (sub[outer] == 0).all()


def test_rendering_is_deterministic_and_noise_is_seeded():
    cam = make_camera("pinhole", SIZE)
    m = Motion.rotation((0, 1, 0), 0.02)
    a = render_sequence(cam, SCENE, m, 2, noise_sigma=2.0, seed=5).images
    b = render_sequence(cam, SCENE, m, 2, noise_sigma=2.0, seed=5).images
    c = render_sequence(cam, SCENE, m, 2).images
    assert np.array_equal(a, b)
    assert 1.0 < np.std(a.astype(float) - c) < 3.0


@pytest.mark.parametrize("kind", ("pinhole", "fisheye"))
def test_rotation_resample_re_renders_a_rotation(kind):
    cam = make_camera(kind, SIZE, seed=0)
    m = Motion.rotation((0.5, 0.2, 1.0), np.radians(5))
    seq = render_sequence(cam, SCENE, m, 2)
    out = rotation_resample(cam, seq.images[0], seq.poses[1].R)
    p = _grid(SIZE, 3.0, 6.0)
    seen = np.isfinite(true_matches(cam, SCENE, seq.poses[1], seq.poses[0], p)).all(axis=1)
    p = p[seen].astype(int)
    diff = np.abs(out[p[:, 1], p[:, 0]].astype(float) - seq.images[1][p[:, 1], p[:, 0]])
    other = np.abs(seq.images[0][p[:, 1], p[:, 0]].astype(float) - seq.images[1][p[:, 1], p[:, 0]])
    assert np.median(diff) < 4.0 and np.mean(other) > 3 * np.mean(diff)


def test_plane_translation_resample_re_renders_a_translation_of_a_flat_wall():
    scene = TexturedScene(seed=3, relief=0.0)
    cam = make_camera("pinhole", SIZE, fov_deg=50)
    t = np.array([0.3, -0.2, 0.4])
    seq = render_sequence(cam, scene, Motion.translation(t, np.linalg.norm(t)), 2)
    front = scene.centre[2] + scene.half_size[2]                 # the wall z = front
    out = plane_translation_resample(cam, seq.images[0], ((0, 0, 1), front), t)
    p = _grid(SIZE, 3.0, 8.0)
    X, wall = cast(scene, np.zeros_like(np.c_[p, p[:, :1]]) + t, true_rays(cam, seq.poses[1], p))
    p = p[wall == 5].astype(int)
    assert len(p) > 500
    diff = np.abs(out[p[:, 1], p[:, 0]].astype(float) - seq.images[1][p[:, 1], p[:, 0]])
    assert np.mean(diff) < 3.0


def test_bad_input_is_refused_with_one_line_reasons():
    pin = make_camera("pinhole", SIZE)
    cases = [
        lambda: render_sequence(make_camera("spherical", SIZE), SCENE, Motion.rotation((0, 0, 1), 0.1), 2),
        lambda: render_sequence(pin, SCENE, Motion.translation((1, 0, 0), 2.0), 5),
        lambda: render_sequence(pin, SCENE, Motion.rotation((0, 0, 1), 0.1), 0),
        lambda: Motion("spiral"),
        lambda: Motion.rotation((0, 0, 0), 0.1),
        lambda: TexturedScene(half_size=(1, 1, -1)),
        lambda: TexturedScene(relief=5.0),
        lambda: TexturedScene(finest=0.001),
        lambda: rotation_resample(pin, np.zeros((10, 10), np.uint8), np.eye(3)),
        lambda: rotation_resample(pin, np.zeros(SIZE[::-1], np.uint8), 2 * np.eye(3)),
        lambda: plane_translation_resample(pin, np.zeros(SIZE[::-1], np.uint8), ((0, 0, 1), 1.0), (0, 0, 2)),
    ]
    for case in cases:
        with pytest.raises(SceneError) as err:
            case()
        assert isinstance(err.value, RaycalError) and "\n" not in str(err.value)


def test_poses_compose_with_a_start_pose():
    start = Pose(rotation_about((1, 0, 0), 0.3), np.array([0.5, 0.0, 0.2]))
    m = Motion("general", axis=(0, 1, 0), angle=0.1, direction=(0, 0, 1), step=0.25, start=start)
    R, c = m.pose(3)
    assert np.allclose(R, start.R @ rotation_about((0, 1, 0), 0.3))
    assert np.allclose(c, start.centre + start.R @ [0, 0, 0.75])
