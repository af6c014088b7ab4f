"""Pose of a grid against calibrated rays (docs/algorithms.md §7.3): linear (inhomogeneous for
non-central rays, homogeneous null vector for central rays), ray–point refinement,
RANSAC."""

import numpy as np
import pytest

from core.calib import DegenerateConfiguration, pose_from_rays, pose_from_rays_ransac
from core.calib.pose import ray_point_residuals
from core.sim.truth import make_truth

CAMS = [("central", "central"), ("axial", "axial"), ("stereo", "axial"), ("rig", "noncentral"),
        ("noncentral", "noncentral")]


@pytest.mark.parametrize("planar", [True, False])
@pytest.mark.parametrize("camera,kind", CAMS)
def test_exact_pose(camera, kind, planar):
    tr = make_truth(camera, K=3, n=60, planar=planar, seed=3)
    for refine in (False, True):
        R, t = pose_from_rays(tr.o, tr.d, tr.Q[2], kind=kind, refine=refine)
        np.testing.assert_allclose(R, tr.R[2], atol=1e-9)
        np.testing.assert_allclose(t, tr.t[2], atol=1e-9 * np.linalg.norm(tr.t[2]))


def test_minimum_points_and_nan_rows():
    tr = make_truth("central", K=3, n=8, seed=4)
    o, d, Q = tr.o.copy(), tr.d.copy(), tr.Q[1].copy()
    o[5:], d[5:] = np.nan, np.nan                         # 5 rows left: enough for central planar
    R, t = pose_from_rays(o, d, Q, kind="central")
    np.testing.assert_allclose(R, tr.R[1], atol=1e-9)
    with pytest.raises(DegenerateConfiguration, match="at least 4"):
        pose_from_rays(tr.o[:3], tr.d[:3], Q[:3], kind="central")
    with pytest.raises(DegenerateConfiguration, match="at least 5"):
        pose_from_rays(tr.o[:4], tr.d[:4], Q[:4], kind="noncentral")


def test_central_points_on_positive_half_rays():
    tr = make_truth("central", K=3, n=40, seed=5)
    R, t = pose_from_rays(tr.o, tr.d, tr.Q[1], kind="central")
    X = tr.Q[1] @ R.T + t - tr.center
    assert (np.einsum("ni,ni->n", X, tr.d) > 0).all()


def test_nearly_central_rays_fall_back_to_the_central_variant():
    """A tiny spread of origins makes the inhomogeneous system ill-conditioned (§7.3)."""
    tr = make_truth("central", K=3, n=60, seed=6)
    o = tr.o + 1e-9 * np.random.default_rng(0).normal(size=tr.o.shape)
    R, t = pose_from_rays(o, tr.d, tr.Q[2], kind="noncentral")
    np.testing.assert_allclose(R, tr.R[2], atol=1e-6)


def test_noisy_pose_is_refined_by_ray_point_cost():
    tr = make_truth("rig", K=3, n=150, seed=7)
    rng = np.random.default_rng(1)
    Q = tr.Q[2] + np.column_stack([rng.normal(0, 1e-3, (150, 2)), np.zeros(150)])
    R0, t0 = pose_from_rays(tr.o, tr.d, Q, kind="noncentral", refine=False)
    R1, t1 = pose_from_rays(tr.o, tr.d, Q, kind="noncentral", refine=True)
    c0 = np.sum(ray_point_residuals(R0, t0, tr.o, tr.d, Q) ** 2)
    c1 = np.sum(ray_point_residuals(R1, t1, tr.o, tr.d, Q) ** 2)
    assert c1 <= c0
    assert np.abs(R1 - tr.R[2]).max() < 2e-3


@pytest.mark.parametrize("camera,kind", [("central", "central"), ("rig", "noncentral")])
def test_ransac_pose_flags_planted_outliers(camera, kind):
    tr = make_truth(camera, K=3, n=200, seed=8)
    rng = np.random.default_rng(2)
    bad = rng.choice(200, 20, replace=False)
    Q = tr.Q[2].copy()
    Q[bad, :2] += rng.uniform(0.3, 1.0, (20, 2)) * rng.choice([-1, 1], (20, 2))
    R, t, inl = pose_from_rays_ransac(tr.o, tr.d, Q, kind=kind, threshold=0.01, seed=0)
    np.testing.assert_allclose(R, tr.R[2], atol=1e-8)
    assert set(np.flatnonzero(~inl)) == set(bad)
