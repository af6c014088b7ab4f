"""Hough clustering of rays, the synthetic image planes and the re-projection BA
(core/sfm/clusters.py, core/sfm/reprojection_ba.py, spec §7.4)."""
import numpy as np
import pytest
from sfm_rays import perturbed, ray_scene

from core.sfm.bundle import PoseLayout, ray_point_ba
from core.sfm.clusters import cluster_rays, image_frame, plane_normal
from core.sfm.errors import SfmError
from core.sfm.reprojection_ba import cluster_views, reprojection_ba, reprojection_residual
from core.sim import make_camera


def _rays(cam, n=300, seed=0):
    rng = np.random.default_rng(seed)
    w, h = cam.image_size
    o, d = cam.unproject(rng.uniform([0, 0], [w - 1, h - 1], (n, 2)))
    ok = np.isfinite(o).all(1) & np.isfinite(d).all(1)
    return o[ok], d[ok]


@pytest.mark.parametrize("typ, k", [("pinhole", 1), ("fisheye", 1), ("parabolic", 1),
                                     ("stereo", 2), ("rig", 3)])
def test_clusters_of_simulated_cameras(typ, k):
    cam = make_camera(typ, seed=2)
    o, d = _rays(cam)
    cl = cluster_rays(o, d)
    assert cl.n_clusters == k and (cl.labels >= 0).all()
    if typ in ("stereo", "rig"):
        true = np.array(cam.centers)
        near = np.linalg.norm(cl.centres[:, None] - true[None], axis=2).min(1)
        assert near.max() < 1e-6


def test_oblique_rays_are_single_ray_clusters():
    rng = np.random.default_rng(0)
    o = rng.uniform(-1, 1, (200, 3))
    d = rng.normal(size=(200, 3)) + [0, 0, 3]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    assert cluster_rays(o, d).n_clusters == 0


def test_plane_normal_is_the_mean_viewing_direction():
    """The corrected normal: the largest eigenvector of Σ l lᵀ. The thesis's printed null
    vector lies across the viewing direction (|m·a| small) and fails this test."""
    rng = np.random.default_rng(1)
    for axis, half in (([0.2, -0.1, 1.0], 30.0), ([1.0, 0.3, 0.2], 60.0)):
        a = np.asarray(axis) / np.linalg.norm(axis)
        U = image_frame(a).T
        th = np.radians(half) * np.sqrt(rng.uniform(0, 1, 500))
        ph = rng.uniform(0, 2 * np.pi, 500)
        L = np.column_stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)]) @ U.T
        m = plane_normal(L)
        assert m @ a > 0.995
        null = np.linalg.eigh(L.T @ L)[1][:, 0]          # the printed form
        assert abs(null @ a) < 0.2
        F = image_frame(m)
        assert np.allclose(F @ F.T, np.eye(3)) and np.linalg.det(F) == pytest.approx(1.0)


def test_reprojection_jacobian_matches_finite_differences():
    sc = ray_scene(("stereo", "central", "oblique"), n_points=12, seed=4)
    R, t, C = perturbed(sc)
    oc = cluster_views(sc.view, sc.origins, sc.directions)
    assert oc.n_clusters == 3 and (oc.cluster[sc.view == 2] == -1).all()
    layout = PoseLayout(R, t, len(C), True)
    k = np.random.default_rng(1).uniform(100, 500, len(sc.view))
    res = reprojection_residual(sc.origins, sc.directions, oc, 10.0, k)
    x = layout.x0(C) + np.random.default_rng(2).normal(0, 0.05, layout.n)
    y, d_pose, d_point = layout.view_points(x, sc.view, sc.point)
    J = layout.jacobian(sc.view, sc.point, res(y)[1], d_pose, d_point).toarray()
    f = lambda z: res(layout.view_points(z, sc.view, sc.point)[0])[0].ravel()  # noqa: E731
    Jn = np.column_stack([(f(x + e) - f(x - e)) / 2e-6 for e in np.eye(layout.n) * 1e-6])
    assert np.abs(J - Jn).max() < 1e-5 * np.abs(Jn).max()


@pytest.mark.parametrize("kinds", [("stereo", "central"), ("stereo", "stereo", "central")])
def test_reprojection_ba_exact_from_perturbed_start(kinds):
    sc = ray_scene(kinds, n_points=25, seed=5)
    for seed in (1, 2):
        R, t, C = perturbed(sc, seed=seed)
        res = reprojection_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C)
        assert res.method == "reprojection" and res.rms < 1e-9 < res.rms_start
        assert np.abs(res.points - sc.points).max() < 1e-6
        assert np.abs(res.R - sc.R).max() < 1e-8 and np.abs(res.t - sc.t).max() < 1e-6
        assert res.iterations == len(res.history) - 1 >= 1


def test_single_ray_clusters_behave_like_ray_point():
    sc = ray_scene(("oblique", "oblique"), n_points=20, noise=1e-3, seed=6)
    R, t, C = perturbed(sc, seed=3)
    a = reprojection_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C)
    b = ray_point_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C)
    assert a.iterations == b.iterations and np.allclose(a.history, b.history, rtol=1e-9)
    assert np.abs(a.points - b.points).max() < 1e-9


def test_reprojection_ba_with_noise_improves_the_start():
    for seed in range(3):
        sc = ray_scene(("stereo", "central", "stereo"), n_points=40, noise=1e-3, seed=seed)
        R, t, C = perturbed(sc, rot=0.01, trans=0.1, pts=0.1, seed=seed + 7)
        res = reprojection_ba(sc.view, sc.point, sc.origins, sc.directions, R, t, C)
        e0 = np.sqrt(np.mean(np.sum((C - sc.points) ** 2, 1)))
        e1 = np.sqrt(np.mean(np.sum((res.points - sc.points) ** 2, 1)))
        assert res.rms < 0.2 * res.rms_start and e1 < e0


def test_bad_cluster_input_is_refused():
    with pytest.raises(SfmError, match="N ≥ 2"):
        cluster_rays(np.zeros((1, 3)), np.ones((1, 3)))
    with pytest.raises(SfmError, match="finite"):
        plane_normal(np.full((2, 3), np.nan))
    sc = ray_scene(("central", "central"), n_points=5)
    with pytest.raises(SfmError, match="distance"):
        reprojection_ba(sc.view, sc.point, sc.origins, sc.directions, sc.R, sc.t, sc.points,
                        distance=-1.0)
