"""core.sfm.pose: the minimal 3-ray pose (degree-8 resultant) in RANSAC and the linear
many-point pose for central, non-central and nearly central rays (spec §7.3)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.sfm import SfmError, pose_from_rays, pose_p3r, pose_p3r_ransac
from core.sim.sfm_scenes import sfm_scene


def _object_on_rays(cameras, seed=0, noise_px=0.0):
    """Rays of view 1 (its frame, seen rows only), the house in the world frame as the known
    object, and its true pose in view 1: X1 = R Q + t."""
    sc = sfm_scene(cameras, seed=seed, noise_px=noise_px)
    o, d = sc.rays(1) if noise_px else sc.true_rays(1)
    ok = sc.seen[1]
    return o[ok], d[ok], sc.points[ok], sc.R[1].T, -sc.R[1].T @ sc.t[1]


def _pose_error(R, t, Rt, tt):
    return np.degrees(Rotation.from_matrix(R @ Rt.T).magnitude()), np.linalg.norm(t - tt)


@pytest.mark.parametrize("cameras", [("pinhole", "fisheye"), ("pinhole", "rig"),
                                     ("pinhole", "stereo"), ("pinhole", "noncentral")])
def test_the_minimal_3_ray_pose_is_exact_among_its_solutions(cameras):
    o, d, Q, Rt, tt = _object_on_rays(cameras, seed=1)
    rng = np.random.default_rng(0)
    for _ in range(5):
        i = rng.choice(len(Q), 3, replace=False)
        poses = pose_p3r(o[i], d[i], Q[i])
        assert 1 <= len(poses) <= 8
        for R, _ in poses:
            np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
            assert np.linalg.det(R) > 0
        best = min(sum(_pose_error(R, t, Rt, tt)) for R, t in poses)
        assert best < 1e-6


@pytest.mark.parametrize("cameras", [("pinhole", "fisheye"), ("pinhole", "rig")])
def test_3_ray_ransac_rejects_outliers_and_is_exact(cameras):
    o, d, Q, Rt, tt = _object_on_rays(cameras, seed=2)
    rng = np.random.default_rng(1)
    bad = rng.choice(len(Q), len(Q) // 3, replace=False)
    Qb = Q.copy()
    Qb[bad] += rng.normal(0, 2.0, (len(bad), 3))
    R, t, inl = pose_p3r_ransac(o, d, Qb, threshold=0.05, seed=0)
    eR, et = _pose_error(R, t, Rt, tt)
    assert eR < 1e-6 and et < 1e-6
    assert not inl[bad].any() and inl.sum() == len(Q) - len(bad)


@pytest.mark.parametrize("cameras, kind", [(("pinhole", "fisheye"), "central"),
                                           (("pinhole", "rig"), "noncentral"),
                                           (("pinhole", "stereo"), "axial"),
                                           (("pinhole", "noncentral"), "noncentral")])
def test_the_linear_pose_is_exact_for_every_kind(cameras, kind):
    o, d, Q, Rt, tt = _object_on_rays(cameras, seed=3)
    R, t = pose_from_rays(o, d, Q, kind=kind, refine=False)
    eR, et = _pose_error(R, t, Rt, tt)
    assert eR < 1e-6 and et < 1e-6


def test_nearly_central_rays_take_the_central_variant_and_stay_accurate_with_noise():
    o, d, Q, Rt, tt = _object_on_rays(("pinhole", "noncentral"), seed=4, noise_px=0.3)
    R, t = pose_from_rays(o, d, Q, kind="noncentral")
    eR, et = _pose_error(R, t, Rt, tt)
    assert eR < 1.0 and et < 0.05 * np.linalg.norm(tt)
    assert eR > 1e-6                                  # noisy: not an exact answer by luck


def test_bad_input_is_one_clear_error():
    o, d, Q, *_ = _object_on_rays(("pinhole", "fisheye"))
    with pytest.raises(SfmError, match="collinear"):
        pose_p3r(o[:3], d[:3], np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]))
    with pytest.raises(SfmError, match="at least 4"):
        pose_p3r_ransac(o[:3], d[:3], Q[:3], threshold=0.1)
    with pytest.raises(SfmError, match="at least 6"):
        pose_from_rays(o[:5], d[:5], Q[:5], kind="central")
