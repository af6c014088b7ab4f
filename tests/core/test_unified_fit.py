"""The unified model's skew (Mei's and cv2.omnidir's K[0, 1]) and its fit."""
import dataclasses

import numpy as np
import pytest

from core.calib.lm import levenberg_marquardt
from core.calib.parametric import GammaUnified, Observations, calibrate_parametric
from core.models import UnifiedModel
from core.sim import make_camera
from core.sim.scenes import random_board_scene


def _points(n=60, seed=0):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, 3)) * [0.6, 0.6, 0.3]
    P[:, 2] += 1.0
    return P


def test_skew_maps_as_opencv_camera_matrix_and_round_trips():
    """u = fx x_d + s y_d + cx, v = fy y_d + cy (K @ (x_d, y_d, 1)); unproject inverts it."""
    cam = make_camera("hyperbolic", seed=2).with_params(
        [0.8, 300, 305, 320, 240, -0.05, 0.01, 0.001, -0.001, 0.0])
    skewed = dataclasses.replace(cam, skew=2.5)
    P = _points()
    q0, q = cam.project(P), skewed.project(P)
    ok = np.isfinite(q0).all(axis=1)
    assert ok.sum() > 40
    yd = (q0[ok, 1] - cam.cy) / cam.fy
    assert np.allclose(q[ok, 0] - q0[ok, 0], 2.5 * yd, atol=1e-9)
    assert np.allclose(q[ok, 1], q0[ok, 1], atol=1e-12)
    assert np.allclose(skewed.camera_matrix() @ np.c_[(q0[ok] - [cam.cx, cam.cy]) / [cam.fx, cam.fy],
                                                      np.ones(ok.sum())].T,
                       np.c_[q[ok], np.ones(ok.sum())].T, atol=1e-9)
    _, d = skewed.unproject(q[ok])
    u = P[ok] / np.linalg.norm(P[ok], axis=1, keepdims=True)
    assert np.abs(d - u).max() < 1e-10


def test_gamma_parametrisation_jacobian_matches_finite_differences():
    """The optimiser's view (ξ, f/(1+ξ), …, skew/(1+ξ)): chain rule against differences."""
    cam = make_camera("hyperbolic", seed=2).with_params(
        [0.8, 300, 305, 320, 240, -0.05, 0.01, 0.001, -0.001, 1.3])
    g = GammaUnified(cam)
    P = _points(seed=1)
    uv, _, J = g.project_jacobian(P)
    ok = np.isfinite(uv).all(axis=1)
    p0, h = g.params(), 1e-6
    steps = h * np.maximum(1.0, np.abs(p0))
    num = np.stack([(g.with_params(p0 + s * e).project(P) - g.with_params(p0 - s * e).project(P))
                    / (2 * s) for s, e in zip(steps, np.eye(len(p0)))], axis=-1)
    assert np.allclose(J[ok], num[ok], rtol=1e-5, atol=1e-5 * np.abs(num[ok]).max())
    assert np.allclose(g.with_params(p0).model.params(), cam.params(), rtol=1e-14)


def test_fit_recovers_a_skewed_camera_exactly():
    """Noise-free corners of a camera with 1.5 px skew: every parameter is recovered."""
    cam = make_camera("hyperbolic", seed=3).with_params(
        [0.8, 300, 305, 320, 240, -0.05, 0.01, 0.001, -0.001, 1.5])
    ms, _, _ = random_board_scene(cam, 8, seed=3)
    cal = calibrate_parametric(ms, "unified")
    assert cal.rms_px() < 1e-6
    got = dict(zip(cal.model.param_names, cal.model.params()))
    for n, want in zip(cam.param_names, cam.params()):
        assert got[n] == pytest.approx(want, rel=1e-6, abs=1e-7), n


def _skew_and_std(cal):
    i = cal.model.param_names.index("skew")
    return cal.model.skew, float(np.sqrt(cal.record.covariance[i, i]))


def test_a_noisy_skewed_camera_keeps_its_skew():
    """σ 0.3 px, 1.5 px skew: the skew is kept (BIC) and lies within 4 standard errors."""
    for seed in (5, 6):
        cam = dataclasses.replace(make_camera("hyperbolic", seed=seed), skew=1.5)
        ms, _, _ = random_board_scene(cam, 12, noise=0.3, seed=seed)
        s, std = _skew_and_std(calibrate_parametric(ms, "unified"))
        assert 0 < std < 0.6 and abs(s - 1.5) < 4 * std, (seed, s, std)


def test_an_unskewed_camera_is_fitted_without_skew():
    """σ 0.3 px corners of zero-skew cameras: the data do not support a skew (BIC keeps
    it for a |s|/σ_s above √ln n ≈ 2.7, rare under no skew), so the fit leaves it at 0
    on all but at most one of five cameras, and still reports its standard error."""
    kept = 0
    for seed in range(1, 6):
        cam = make_camera("hyperbolic", seed=seed)
        ms, _, _ = random_board_scene(cam, 12, noise=0.3, seed=seed)
        s, std = _skew_and_std(calibrate_parametric(ms, "unified"))
        assert 0 < std < 0.6
        kept += s != 0.0
    assert kept <= 1


def test_recorded_covariance_is_in_the_model_parameters():
    """The fit runs in γ = f/(1+ξ) coordinates; the covariance it records is that of
    (ξ, fx, fy, …): σ² S⁻¹ of the normal equations of the model's own parameters."""
    cam = dataclasses.replace(make_camera("hyperbolic", seed=5), skew=1.0)
    ms, _, _ = random_board_scene(cam, 12, noise=0.3, seed=5)
    cal = calibrate_parametric(ms, "unified", weighted=False)
    obs = Observations.from_matches(ms, weighted=False)
    S = levenberg_marquardt(cal.model, obs.pixels, obs.points, obs.image_index, cal.R, cal.t,
                            max_iter=0).schur
    want = cal.record.sigma_px ** 2 * np.linalg.inv(S)
    got = np.asarray(cal.record.covariance)
    assert np.allclose(np.sqrt(np.diag(got)), np.sqrt(np.diag(want)), rtol=1e-4)


@pytest.mark.parametrize("xi", [0.8, 1.0])
def test_epipolar_camera_of_a_skewed_unified_model_projects_alike(xi):
    """camera_from_model keeps the skew (Unified's H_c = K, Para's skew)."""
    from core.epipolar.adapters import camera_from_model

    m = UnifiedModel(xi=xi, fx=300.0, fy=310.0, cx=320.0, cy=240.0, skew=2.0,
                     image_size=(640, 480))
    P = _points(seed=3)
    q, q_ep = m.project(P), camera_from_model(m).project(P)
    ok = np.isfinite(q).all(axis=1)
    assert ok.sum() > 40
    assert np.allclose(q_ep[ok], q[ok], atol=1e-9)
