"""core.calib.pose.pose_grid / pose_from_model: the robustness policies (plain, RANSAC,
Cauchy) on rays with a few wrong ones, and a frozen model's pose by reprojection."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.calib.errors import CalibrationError
from core.calib.pose import POLICIES, pose_from_model, pose_grid
from core.geometry import unit
from core.models import PinholeModel
from core.sim import planar_grid

R_TRUE = Rotation.from_rotvec([0.2, -0.3, 0.1]).as_matrix()
T_TRUE = np.array([-3.0, -2.0, 20.0])


def rays(kind: str, n_bad: int = 0, seed: int = 0):
    """Rays through the points of a planar grid posed at (R_TRUE, T_TRUE); the first
    n_bad directions replaced by wrong ones."""
    rng = np.random.default_rng(seed)
    Q = planar_grid(8, 6, 1.0)[1]
    X = Q @ R_TRUE.T + T_TRUE
    o = np.zeros_like(X) if kind == "central" else rng.normal(scale=0.5, size=X.shape)
    d = unit(X - o)
    d[:n_bad] = unit(d[:n_bad] + rng.normal(scale=0.2, size=(n_bad, 3)))
    return o, d, Q


@pytest.mark.parametrize("kind", ["central", "noncentral"])
@pytest.mark.parametrize("policy", POLICIES)
def test_every_policy_is_exact_on_exact_rays(kind, policy):
    o, d, Q = rays(kind)
    R, t = pose_grid(o, d, Q, kind, policy=policy, threshold=0.05)
    np.testing.assert_allclose(R, R_TRUE, atol=1e-8)
    np.testing.assert_allclose(t, T_TRUE, atol=1e-7)


@pytest.mark.parametrize("policy,threshold", [("ransac", 0.05), ("cauchy", 0.05), ("cauchy", None)])
def test_robust_policies_ignore_wrong_rays(policy, threshold):
    o, d, Q = rays("noncentral", n_bad=5)
    R, t = pose_grid(o, d, Q, "noncentral", policy=policy, threshold=threshold)
    _, t0 = pose_grid(o, d, Q, "noncentral", policy="plain")
    err, err0 = np.linalg.norm(t - T_TRUE), np.linalg.norm(t0 - T_TRUE)
    assert err0 > 1.0                                   # the wrong rays pull the plain pose
    assert err < (1e-9 if policy == "ransac" else 0.05) * err0


def test_unknown_policy_is_refused():
    o, d, Q = rays("central")
    with pytest.raises(ValueError, match="unknown pose policy"):
        pose_grid(o, d, Q, "central", policy="lsq")


def test_pose_from_model_with_reprojection():
    cam = PinholeModel(fx=800, fy=800, cx=319.5, cy=239.5, k1=-0.1, image_size=(640, 480))
    Q = planar_grid(8, 6, 1.0)[1]
    px = cam.project(Q @ R_TRUE.T + T_TRUE)
    for policy in POLICIES:
        R, t = pose_from_model(cam, px, Q, policy=policy, threshold=0.05, reproject=True)
        np.testing.assert_allclose(R, R_TRUE, atol=1e-8)
        np.testing.assert_allclose(t, T_TRUE, atol=1e-7)
    with pytest.raises(CalibrationError, match="too few"):
        pose_from_model(cam, np.full((8, 2), -50.0), Q[:8])
