"""Wide views of central cameras: equirectangular and cylindrical panoramas, cube maps."""
from __future__ import annotations

import math

import numpy as np
import pytest

from core.sim.cameras import make_camera
from core.synth import PinholeView, SynthError, perspective_map
from core.synth.panorama import (PanoramaView, cube_cross, cube_face_views, cube_map,
                                 panorama_map)


def _angles_deg(model, table, view) -> np.ndarray:
    v, u = np.nonzero(table.valid)
    src = np.column_stack([table.map_x[v, u], table.map_y[v, u]]).astype(float)
    _, d = model.unproject(src)
    want = view.rays(u.astype(float), v.astype(float))
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d, want), -1, 1)))


@pytest.mark.parametrize("camera_type", ["fisheye", "hyperbolic"])
@pytest.mark.parametrize("projection", ["equirectangular", "cylindrical"])
def test_panorama_rays_and_coverage(camera_type, projection):
    """Every valid panorama pixel shows the model's ray of its direction; the valid
    area is exactly the set of directions the camera images (200° / 220° wide)."""
    cam = make_camera(camera_type, image_size=(640, 480), seed=0)
    pano = PanoramaView.make(projection, (360, 180 if projection == "equirectangular" else 120),
                             hfov=360, yaw=10)
    table = panorama_map(cam, pano, step=1, cache=None)
    assert _angles_deg(cam, table, pano).max() < 2e-4        # float32 maps
    fast = panorama_map(cam, pano, cache=None)               # interpolated between nodes
    both = fast.valid & table.valid
    assert (fast.valid == table.valid).mean() > 0.999
    assert np.hypot(fast.map_x - table.map_x, fast.map_y - table.map_y)[both].max() < 0.02
    uu, vv = np.meshgrid(np.arange(360.0), np.arange(table.size[1], dtype=float))
    q = cam.project(pano.rays(uu.ravel(), vv.ravel()))
    expected = cam.in_image(q).reshape(table.valid.shape)
    assert (expected == table.valid).mean() > 0.999
    # more than a hemisphere: wider than any pinhole view could show
    cols = np.nonzero(table.valid[table.size[1] // 2])[0]
    assert len(cols) > 185                     # 1 px per degree


def test_panorama_geometry_conventions():
    eq = PanoramaView.make("equirectangular", (720, 360))
    assert eq.vfov == pytest.approx(180.0)
    centre = eq.rays(np.array([359.5]), np.array([179.5]))
    assert np.allclose(centre, [[0, 0, 1]])
    right = eq.rays(np.array([359.5 + 180]), np.array([179.5]))      # +90° longitude
    assert np.allclose(right, [[1, 0, 0]], atol=1e-12)
    down = eq.rays(np.array([359.5]), np.array([179.5 + 90]))        # +45° latitude
    assert np.allclose(down, [[0, math.sqrt(0.5), math.sqrt(0.5)]], atol=1e-12)
    cyl = PanoramaView.make("cylindrical", (720, 200), hfov=360)
    f = 720 / (2 * math.pi)
    assert cyl.vfov == pytest.approx(math.degrees(2 * math.atan(100 / f)))
    with pytest.raises(SynthError, match="vfov follows"):
        PanoramaView.make("cylindrical", (720, 200), vfov=50)
    with pytest.raises(SynthError, match="unknown panorama"):
        PanoramaView.make("fisheye", (720, 200))
    with pytest.raises(SynthError, match=r"\(0, 180\]"):
        PanoramaView.make("equirectangular", (720, 200), vfov=200)


def test_cube_faces_meet_at_their_edges():
    views = cube_face_views(64, yaw=15, pitch=5, roll=-3)
    edge = np.arange(64, dtype=float)
    lo, hi = np.full(64, -0.5), np.full(64, 63.5)

    def same(a, b):
        a = a / np.linalg.norm(a, axis=1, keepdims=True)
        b = b / np.linalg.norm(b, axis=1, keepdims=True)
        return np.allclose(a, b, atol=1e-12)

    # right edge of the front face = left edge of the right face; and so on round
    ring = ["+z", "+x", "-z", "-x", "+z"]
    for a, b in zip(ring, ring[1:]):
        assert same(views[a].rays(hi, edge), views[b].rays(lo, edge))
    assert same(views["+z"].rays(edge, lo), views["-y"].rays(edge, hi))   # up face above
    assert same(views["+z"].rays(edge, hi), views["+y"].rays(edge, lo))   # down face below


def test_cube_map_of_a_fisheye():
    cam = make_camera("fisheye", image_size=(640, 480))
    img = np.full((480, 640), 200, np.uint8)
    faces = cube_map(cam, img, face=48)
    assert set(faces) == {"+x", "-x", "+y", "-y", "+z", "-z"}
    assert (faces["+z"] == 200).all()                 # the front is fully seen
    assert (faces["-z"] == 0).all()                   # 200°: nothing behind
    side = (faces["+x"] == 200).mean()
    assert 0.5 < side < 0.75                          # a bit more than half (100° of 90+45)
    front = perspective_map(cam, PinholeView.make((48, 48), fov=90)).apply(img)
    assert np.array_equal(front, faces["+z"])
    cross = cube_cross(faces)
    assert cross.shape == (144, 192)
    assert np.array_equal(cross[48:96, 48:96], faces["+z"])
    assert np.array_equal(cross[0:48, 48:96], faces["-y"])
