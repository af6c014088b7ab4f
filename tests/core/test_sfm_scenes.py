"""core.sim.sfm_scenes: SfM scenes with ground truth for every camera mixture."""
import numpy as np
import pytest

from core.errors import RaycalError
from core.sim.sfm_scenes import ALIASES, sfm_scene


def _ray_point_distance(o, d, X):
    w = X - o
    return np.linalg.norm(w - np.einsum("ij,ij->i", w, d)[:, None] * d, axis=1)


@pytest.mark.parametrize("cameras", [("pinhole", "fisheye"), ("parabolic", "pinhole"),
                                     ("stereo", "fisheye"), ("rig", "noncentral"),
                                     ("axial", "hyperbolic", "pinhole")])
def test_true_rays_pass_through_the_points_in_each_view(cameras):
    sc = sfm_scene(cameras, seed=3)
    V, N = len(cameras), len(sc.points)
    assert sc.R.shape == (V, 3, 3) and sc.t.shape == (V, 3) and sc.pixels.shape == (V, N, 2)
    np.testing.assert_allclose(sc.R[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(sc.t[0], 0, atol=1e-12)
    np.testing.assert_allclose(sc.R @ np.swapaxes(sc.R, 1, 2),
                               np.broadcast_to(np.eye(3), sc.R.shape), atol=1e-12)
    assert np.all(np.linalg.det(sc.R) > 0)
    for v in range(V):
        seen = sc.seen[v]
        assert seen.sum() >= 0.8 * N
        o, d = sc.true_rays(v)
        X = sc.points_in(v)
        assert _ray_point_distance(o[seen], d[seen], X[seen]).max() < 1e-8 * sc.scene_size
        assert np.all(np.einsum("ij,ij->i", X[seen] - o[seen], d[seen]) > 0)   # in front


def test_house_labels_corners_and_perpendicular_walls():
    sc = sfm_scene(("pinhole", "pinhole"), scene="house", n_points=40)
    assert len(sc.corners) == 8 and np.all(sc.planes[sc.corners] == -1)
    C = sc.points[sc.corners]
    d = np.linalg.norm(C[:, None] - C[None], axis=-1)
    assert np.isclose(d.max(), np.sqrt(8 ** 2 + 5 ** 2 + 6 ** 2))      # the house's diagonal
    for a, b in sc.perpendicular:
        na = np.linalg.svd(sc.points[sc.planes == a] - sc.points[sc.planes == a].mean(0))[2][2]
        nb = np.linalg.svd(sc.points[sc.planes == b] - sc.points[sc.planes == b].mean(0))[2][2]
        assert abs(na @ nb) < 1e-9


def test_noise_and_cloud_and_the_kinds():
    clean = sfm_scene(("stereo", "rig"), scene="cloud", n_points=50, seed=1)
    noisy = sfm_scene(("stereo", "rig"), scene="cloud", n_points=50, noise_px=0.5, seed=1)
    assert clean.kinds == ("axial", "noncentral") and len(clean.corners) == 0
    err = (noisy.pixels - noisy.true_pixels)[noisy.seen]
    assert 0.3 < np.std(err) < 0.7
    np.testing.assert_allclose(clean.true_pixels[clean.seen], noisy.true_pixels[clean.seen])


def test_rig_matches_within_keep_each_point_in_one_sub_camera():
    sc = sfm_scene(("stereo", "stereo"), rig_matches="within", seed=0)
    half = sc.models[0].image_size[0] // 2
    both = sc.seen.all(0)
    left = sc.pixels[:, both, 0] < half - 0.5
    assert np.all(left[0] == left[1]) and 0 < left[0].mean() < 1


@pytest.mark.parametrize("kwargs, match", [
    (dict(cameras=("pinhole",)), "at least 2 views"), (dict(scene="castle"), "unknown SfM scene"),
    (dict(cameras=("pinhole", "telescope")), "unknown SfM camera"),
    (dict(noise_px=-1.0), "noise_px"), (dict(rig_matches="some"), "rig_matches")])
def test_bad_input_is_one_clear_error(kwargs, match):
    with pytest.raises(RaycalError, match=match):
        sfm_scene(**kwargs)


def test_aliases_are_real_camera_types():
    kinds = {name: sfm_scene((name, "pinhole")).kinds[0] for name in ALIASES}
    assert kinds == {"noncentral": "noncentral", "axial": "axial", "catadioptric": "central"}
