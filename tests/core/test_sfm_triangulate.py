"""core.sfm.triangulate: mid-point with its conditioning check, and the optimal refinement."""
import numpy as np
import pytest

from core.sfm import SfmError, midpoint, triangulate
from core.sim.sfm_scenes import sfm_scene


def _world_rays(sc, noisy=False):
    """(N, V, 3) origins and directions of every view in the world frame."""
    O, D = [], []
    for v in range(len(sc.models)):
        o, d = sc.rays(v) if noisy else sc.true_rays(v)
        O.append(o @ sc.R[v].T + sc.t[v])
        D.append(d @ sc.R[v].T)
    return np.stack(O, 1), np.stack(D, 1)


@pytest.mark.parametrize("cameras", [("pinhole", "fisheye"), ("stereo", "rig", "axial")])
def test_exact_rays_give_the_points_exactly(cameras):
    sc = sfm_scene(cameras, seed=2)
    O, D = _world_rays(sc)
    for optimal in (False, True):
        tri = triangulate(O, D, optimal=optimal)
        seen = sc.seen.sum(0) >= 2
        assert np.array_equal(tri.ok, seen)
        np.testing.assert_allclose(tri.points[seen], sc.points[seen], atol=1e-9 * sc.scene_size)
        assert np.all(np.isnan(tri.points[~seen]))
    np.testing.assert_allclose(midpoint(O, D)[seen], sc.points[seen], atol=1e-9 * sc.scene_size)


def _angular_cost(P, O, D):
    """(N,) Σ_k ‖(I − d dᵀ)(P − o)‖² / depth² over each point's rays."""
    w = P[:, None] - O
    depth = np.einsum("nkj,nkj->nk", w, D)
    perp = w - depth[..., None] * D
    return np.sum(np.sum(perp ** 2, -1) / depth ** 2, 1)


def test_the_optimal_refinement_lowers_the_angular_cost_of_noisy_rays():
    rng = np.random.default_rng(0)
    P = rng.uniform(-2, 2, (300, 3)) + [0, 0, 10]
    C = np.array([[0.0, 0, 0], [4.0, 0, 6.0], [-3.0, 1, 2]])   # views at unequal depths
    O = np.broadcast_to(C, (300, 3, 3)).copy()
    D = P[:, None] - O
    D /= np.linalg.norm(D, axis=2, keepdims=True)
    D = D + 2e-3 * rng.standard_normal(D.shape)               # the same angular noise
    D /= np.linalg.norm(D, axis=2, keepdims=True)
    mid = _angular_cost(triangulate(O, D, optimal=False).points, O, D)
    opt = _angular_cost(triangulate(O, D, optimal=True).points, O, D)
    assert np.all(opt <= mid * (1 + 1e-6))
    assert np.median(opt / mid) < 0.97


def test_parallel_rays_are_flagged_and_not_triangulated():
    O = np.array([[[0.0, 0, 0], [1.0, 0, 0]], [[0.0, 0, 0], [1.0, 0, 0]]])
    D = np.array([[[0.0, 0, 1], [0.0, 0, 1]], [[0.0, 0, 1], [-0.5, 0, 1]]])
    tri = triangulate(O, D)
    assert list(tri.ok) == [False, True] and np.isnan(tri.points[0]).all()
    assert tri.cond[0] > 1e6 > tri.cond[1]
    np.testing.assert_allclose(tri.points[1], [0, 0, 2], atol=1e-12)


def test_bad_input_is_one_clear_error():
    with pytest.raises(SfmError, match=r"\(N, K, 3\)"):
        triangulate(np.zeros((4, 2, 3)), np.ones((4, 3, 3)))
    with pytest.raises(SfmError, match="zero direction"):
        triangulate(np.zeros((1, 2, 3)), np.zeros((1, 2, 3)))
