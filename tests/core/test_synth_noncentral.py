"""Fixed-depth views of non-central cameras: exact on the chosen surface, parallax off it."""
from __future__ import annotations

import numpy as np
import pytest

from core.sim.cameras import make_camera
from core.synth import PinholeView, SynthError, perspective_map
from core.synth.maps import camera_frame
from core.synth.noncentral import approximate_center, depth_view_map


def _scene_points(view, table, center, Rc, depth, surface):
    v, u = np.nonzero(table.valid)
    d = view.rays(u.astype(float), v.astype(float))
    if surface == "plane":
        lam = depth / (d @ np.array(view.R)[:, 2])
    else:
        lam = depth / np.linalg.norm(d, axis=1)
    X = center + (d * lam[:, None]) @ Rc.T
    src = np.column_stack([table.map_x[v, u], table.map_y[v, u]]).astype(float)
    return X, src


def _ray_distance(model, src, X):
    o, d = model.unproject(src)
    return np.linalg.norm(np.cross(X - o, d), axis=1)


@pytest.mark.parametrize("camera_type", ["rig", "hyperbolic-offaxis", "spherical"])
@pytest.mark.parametrize("surface", ["plane", "sphere"])
def test_exact_at_the_chosen_depth(camera_type, surface):
    cam = make_camera(camera_type, image_size=(480, 360))
    view = PinholeView.make((96, 72), fov=80, yaw=5)
    depth = 15.0
    table = depth_view_map(cam, view, depth, surface, cache=None)
    assert table.valid.mean() > 0.3
    center = approximate_center(cam)
    _, Rc = camera_frame(cam)
    X, src = _scene_points(view, table, center, Rc, depth, surface)
    # each source pixel's ray passes through the scene point its view pixel sees
    assert np.median(_ray_distance(cam, src, X)) < 1e-4 * depth
    assert np.percentile(_ray_distance(cam, src, X), 99) < 1e-3 * depth


def test_not_exact_off_the_chosen_depth():
    """Points at another depth are imaged elsewhere: the parallax the docstring warns of."""
    cam = make_camera("rig", image_size=(480, 360))
    view = PinholeView.make((96, 72), fov=60)
    near = depth_view_map(cam, view, 5.0, cache=None)
    far = depth_view_map(cam, view, 50.0, cache=None)
    both = near.valid & far.valid
    shift = np.hypot(near.map_x - far.map_x, near.map_y - far.map_y)[both]
    assert np.median(shift) > 1.0


def test_central_model_any_depth_is_the_perspective_view():
    cam = make_camera("parabolic", image_size=(480, 360), seed=2)
    assert np.allclose(approximate_center(cam), 0, atol=1e-9)
    view = PinholeView.make((80, 60), fov=70, yaw=60)
    p = perspective_map(cam, view, cache=None)
    for depth in (0.5, 40.0):
        q = depth_view_map(cam, view, depth, "sphere", cache=None)
        assert np.array_equal(p.valid, q.valid)
        assert np.abs(p.map_x - q.map_x)[p.valid].max() < 1e-3


def test_errors():
    cam = make_camera("rig", image_size=(480, 360))
    view = PinholeView.make((32, 24), fov=60)
    with pytest.raises(SynthError, match="positive distance"):
        depth_view_map(cam, view, 0.0)
    with pytest.raises(SynthError, match="surface"):
        depth_view_map(cam, view, 10.0, surface="cylinder")
