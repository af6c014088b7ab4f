"""Calibration of the smooth central model against the simulator's ground truth."""
import numpy as np
import pytest

from core.calib.compare import MODELS, calibrate, n_params, pose_with_frozen_model
from core.calib.errors import CalibrationError
from core.calib.parametric import Observations, reprojection_residuals
from core.calib import spline
from core.calib.result import Calibration
from core.calib.spline import (NO_CORRECTION, calibrate_spline, cv_grid, inner_folds, knot_curve,
                               pick_candidate, spline_from_model)
from core.calib.spline_bundle import SplineProblem, bundle_spline
from core.geometry import pose_vectors
from core.sim import make_camera, observe_sparse, planar_grid, random_poses


def scene(kind="fisheye", noise=0.0, n=12, seed=1):
    cam = make_camera(kind, image_size=(640, 480), seed=seed)
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(cam, pts, n, seed=seed)
    return cam, observe_sparse(cam, ids, pts, R, t, noise_px=noise, seed=seed).matches


def aligned_angles(model, truth, ms) -> np.ndarray:
    """Ray angle errors (rad) at every board corner of ``ms`` (the calibrated area),
    after the rotation that best aligns the rays (the frame is fixed up to one)."""
    g = np.concatenate([ms[i].active()[0] for i in ms.ids()])
    d0, d1 = truth.unproject(g)[1], model.unproject(g)[1]
    ok = np.isfinite(d0).all(1) & np.isfinite(d1).all(1)
    assert ok.mean() > 0.99
    U, _, Vt = np.linalg.svd(d1[ok].T @ d0[ok])
    d1 = d1[ok] @ (U @ np.diag([1, 1, np.linalg.det(U @ Vt)]) @ Vt)
    return np.arctan2(np.linalg.norm(np.cross(d1, d0[ok]), axis=1), (d1 * d0[ok]).sum(1))


def held_out(model, ms, test):
    e = []
    for i in test:
        px, X = ms[i].active()
        R, t = pose_with_frozen_model(model, px, X)
        e.append(np.linalg.norm(model.project(X @ R.T + t) - px, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(e) ** 2)))


@pytest.fixture(scope="module")
def exact():
    cam, ms = scene()
    return cam, ms, calibrate_spline(ms, knots=13, smoothness=0.1, starts=("unified",))


def test_noise_free_smooth_camera_is_recovered(exact):
    """A Kannala–Brandt fisheye (200°) is not a spline, but a smooth one: from a poor
    start (the unified model) the fit reaches its rays to a small fraction of a pixel."""
    cam, ms, cal = exact
    assert cal.record.start == "unified" and cal.model.knots[0] == 13
    assert cal.rms_px() < 0.05              # 1 px ≈ 7.6 mrad here
    assert np.median(aligned_angles(cal.model, cam, ms)) < 3e-4
    assert len(cal.image_ids) == len(ms.accepted())
    m = cal.model                 # the radial profile (13, as many as across x) counts too
    assert m.radial.size == 13
    assert n_params(cal) == cal.record.n_params == m.coeffs.size + 13 + 6 * len(cal.image_ids)


@pytest.mark.parametrize("radial", [0, 8])
def test_spline_data_is_recovered_exactly(radial):
    """Data from a spline model itself (with or without a radial profile): the bundle
    adjustment started from perturbed control points and poses returns to the truth."""
    fish, ms0 = scene()
    rng = np.random.default_rng(0)
    truth = spline_from_model(fish, fish.image_size, 7, Observations.from_matches(ms0).pixels,
                              radial)
    truth = truth.with_coeffs(rng.normal(0, 2.0, truth.coeffs.shape),
                              rng.normal(0, 2.0, radial))
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(fish, pts, 12, seed=2)
    ms = observe_sparse(truth, ids, pts, R, t, seed=2).matches
    obs = Observations.from_matches(ms)
    start = truth.with_coeffs(truth.coeffs + rng.normal(0, 0.5, truth.coeffs.shape),
                              truth.radial + rng.normal(0, 0.5, radial))
    k = [int(i[4:]) for i in obs.image_ids]
    m, R1, t1, _ = bundle_spline(start, obs, R[k], t[k] + rng.normal(0, 0.01, (len(k), 3)),
                                 smoothness=0.0)
    e = np.linalg.norm(reprojection_residuals(m, obs, R1, t1), axis=1)
    assert np.sqrt(np.mean(e ** 2)) < 1e-4
    assert np.median(aligned_angles(m, truth, ms)) < 2e-5      # 1 px ≈ 7.6 mrad here


def test_noise_is_handled_gracefully():
    """σ 0.3 px: training RMS ≈ σ √2 (less the parameters), held-out RMS within 10 % of
    the true family's fit, ray errors at most twice that fit's."""
    cam, ms = scene(noise=0.3, n=16, seed=3)
    test = sorted(im.image_id for im in ms.accepted())[12:]
    cal = calibrate_spline(ms, knots=9, smoothness=0.1, exclude=test, starts=("fisheye",))
    true = calibrate(ms, "fisheye", exclude=test)
    assert 0.3 < cal.rms_px() < 0.45
    assert held_out(cal.model, ms, test) < 1.1 * held_out(true.model, ms, test)
    own = np.median(aligned_angles(true.model, cam, ms))
    assert np.median(aligned_angles(cal.model, cam, ms)) < 2 * own + 1e-3


@pytest.mark.parametrize("radial", [0, 6])
def test_jacobian_matches_finite_differences(radial):
    cam, ms = scene(noise=0.3, n=4)
    obs = Observations.from_matches(ms)
    m = spline_from_model(cam, cam.image_size, 6, obs.pixels, radial)
    cal = calibrate(ms, "fisheye")
    prob = SplineProblem(m, obs)
    rng = np.random.default_rng(0)
    x = np.concatenate([prob.c0 + rng.normal(0, 0.5, prob.c0.size),
                        pose_vectors(cal.R, cal.t).ravel()])
    J = prob.jacobian(x).toarray()
    fd = np.empty_like(J)
    for j in range(x.size):
        h = 1e-6 * max(1.0, abs(x[j]))
        e = np.zeros_like(x)
        e[j] = h
        fd[:, j] = (prob.residual(x + e) - prob.residual(x - e)) / (2 * h)
    assert np.abs(J - fd).max() < 1e-4 * np.abs(fd).max()
    assert prob.jacobian(x).nnz <= 2 * len(obs.pixels) * 26 + prob.reg.nnz  # 16 + 4 + 6 per row


def rippled(cam, amplitude=3.0, n=14):
    """``cam`` with a radial ripple (a mirror's profile error, about ``amplitude`` px): a
    spline over it whose radial profile is a sine of period 4 of its 14 control points,
    no 2-D part."""
    _, ms = scene(n=n)
    m = spline_from_model(cam, cam.image_size, 4, Observations.from_matches(ms).pixels, 14)
    return m.with_coeffs(m.coeffs, amplitude * np.sin(np.pi / 2 * np.arange(14)))


@pytest.mark.parametrize("seed", [5, 6, 7])
def test_a_radial_ripple_is_followed_by_the_profile_not_by_a_coarse_grid(monkeypatch, seed):
    """A rotationally symmetric ripple (period 4 of 14 control points over the observed
    radii), σ 0.3 px, a weak penalty: with its radial profile a coarse 6-knot spline
    predicts held-out boards within 10 % of the truth's own error; the 2-D grid alone
    does clearly worse."""
    cam, _ = scene()
    truth = rippled(cam)
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(cam, pts, 20, seed=seed)
    ms = observe_sparse(truth, ids, pts, R, t, noise_px=0.3, seed=seed).matches
    test = sorted(im.image_id for im in ms.accepted())[14:]
    fits = {}
    for nr in (14, 0):
        monkeypatch.setattr(spline, "radial_knots", lambda nx: nr)
        fits[nr] = calibrate_spline(ms, knots=6, smoothness=1e-4, exclude=test,
                                    starts=("fisheye",)).model
        assert fits[nr].radial.size == nr
    floor, with_profile = held_out(truth, ms, test), held_out(fits[14], ms, test)
    assert with_profile < 1.1 * floor
    assert held_out(fits[0], ms, test) > 1.1 * with_profile
