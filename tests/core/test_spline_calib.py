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


def test_knots_and_smoothness_by_cross_validation():
    """The inner CV scores "no correction" and every (knots, smoothness) tried, each fold
    from its own start refitted on its training images."""
    cam, ms = scene(noise=0.3, n=9, seed=4)
    obs = Observations.from_matches(ms)
    folds = inner_folds("fisheye", obs, cam.image_size)
    assert len(folds) == 3 and all(f[3] is not None for f in folds)
    assert all(not np.isin(f[0], f[1]).any() for f in folds)
    curve, per_image = cv_grid(folds, obs, cam.image_size, choices=(4, 7), smoothness=(0.1, 10.0))
    assert (NO_CORRECTION, np.inf) in curve and (4, 0.1) in curve and (4, 10.0) in curve
    assert all(np.isfinite(v) and v > 0.2 for v in curve.values())
    n = len(obs.pixels)
    for key, v in curve.items():          # every image held out once: the pooled RMS
        assert per_image[key].shape == (len(obs.image_ids),)
        assert abs(np.sqrt(per_image[key].sum() / n) - v) < 1e-9 * v
    assert set(knot_curve(curve)) <= {NO_CORRECTION, 4, 7}


def test_the_simplest_candidate_within_tolerance_is_picked():
    none = (NO_CORRECTION, np.inf)
    assert pick_candidate({none: 1.0, (4, 1.0): 0.995, (4, 10.0): 0.9, (7, 1.0): 0.7}) == (7, 1.0)
    assert pick_candidate({none: 1.0, (4, 1.0): 0.995}) == none
    assert pick_candidate({none: 1.0, (4, 1.0): 0.9, (4, 10.0): 0.905}) == (4, 10.0)
    assert knot_curve({none: 1.0, (4, 1.0): 0.9, (4, 10.0): 0.95}) == {0: 1.0, 4: 0.9}


def test_a_correction_must_beat_no_correction_beyond_the_scatter():
    """Per-image squared errors: a lower pooled RMS won by one image only is noise."""
    none, a = (NO_CORRECTION, np.inf), (4, 1.0)
    curve = {none: 1.0, a: 0.9}
    rng = np.random.default_rng(0)
    base = rng.uniform(5, 15, 20)
    lucky = base.copy()
    lucky[3] -= 30.0                                   # one image, large gain
    steady = base - rng.uniform(0.8, 1.2, 20)          # every image a little better
    assert pick_candidate(curve, {none: base, a: lucky}) == none
    assert pick_candidate(curve, {none: base, a: steady}) == a


def test_images_no_fold_tests_stay_out_of_the_paired_comparison():
    """A fold left out of the search (a line model's inner fold without a start) leaves
    its images NaN, not zero gain, in every candidate's per-image errors."""
    folds = [(None, np.array([0, 2, 4]), None, None)]
    rms, sse = spline.image_scores(folds, [[np.ones(3), np.full(3, 2.0), np.full(3, 3.0)]], 6)
    assert np.isnan(sse[[1, 3, 5]]).all() and np.allclose(sse[[0, 2, 4]], [3, 12, 27])
    assert rms == pytest.approx(np.sqrt(14 / 3))
    none, a = (NO_CORRECTION, np.inf), (4, 1.0)
    gap = np.full(6, np.nan)
    gain = np.array([1.0, 1.1, 0.9, 1.0])
    worse, better = gap.copy(), gap.copy()
    worse[:4], better[:4] = 10.0, 10.0 - gain
    assert pick_candidate({none: 1.0, a: 0.9}, {none: worse, a: better}) == a


@pytest.mark.parametrize("seed", [5, 6])
def test_the_chosen_spline_predicts_as_well_as_the_true_family(seed):
    """σ 0.3 px on a Kannala–Brandt camera with its own family as the start: whatever
    the inner CV picks (often no correction: then exactly the start's predictions), the
    held-out RMS is within 3 % of the fisheye model's."""
    cam, ms = scene(noise=0.3, n=14, seed=seed)
    test = sorted(im.image_id for im in ms.accepted())[10:]
    cal = calibrate_spline(ms, exclude=test, starts=("fisheye",))
    true = calibrate(ms, "fisheye", exclude=test)
    assert held_out(cal.model, ms, test) < 1.03 * held_out(true.model, ms, test)
    if cal.record.smoothness == np.inf:
        assert not cal.model.coeffs.any() and any("no spline correction" in w for w in cal.warnings)
        d = true.model.unproject(ms[cal.image_ids[0]].active()[0])[1]
        assert np.abs(cal.model.project(d) - true.model.project(d)).max() < 0.05


def test_comparison_offers_the_spline_and_its_record_round_trips(exact):
    _, ms, cal = exact
    assert "spline-central" in MODELS
    assert n_params(cal) == cal.model.coeffs.size + cal.model.radial.size + 6 * len(cal.image_ids)
    back = Calibration.from_dict(cal.to_dict())
    assert back.model.to_dict() == cal.model.to_dict()
    assert back.record == cal.record


@pytest.mark.parametrize("kw, match", [({"knots": 2}, "knots"), ({"knots": 5.5}, "knots"),
                                       ({"smoothness": -1.0}, "smoothness"),
                                       ({"smoothness": np.nan}, "smoothness")])
def test_bad_requests_are_refused(exact, kw, match):
    _, ms, _ = exact
    with pytest.raises(CalibrationError, match=match):
        calibrate_spline(ms, **kw)


def test_too_few_images_are_refused():
    _, ms = scene(n=4)
    keep = sorted(im.image_id for im in ms.accepted())[:2]
    with pytest.raises(CalibrationError, match="at least 3 images"):
        calibrate_spline(ms, knots=5, exclude=set(ms.ids()) - set(keep))


@pytest.mark.parametrize("smoothness", [0.0, 0.1])
def test_bundle_reaches_the_least_squares_optimum(smoothness):
    """The normal-equation Levenberg–Marquardt of bundle_spline ends at least as low as
    MINPACK on the same residuals (σ 0.3 px, 6 knots), at its optimum when the penalty
    makes the problem well posed (with the ridge alone MINPACK stops early)."""
    from scipy.optimize import least_squares

    cam, ms = scene(noise=0.3, n=6, seed=5)
    obs = Observations.from_matches(ms)
    cal = calibrate(ms, "fisheye")
    m0 = spline_from_model(cal.model, cam.image_size, 6, obs.pixels, 6)
    m, R, t, sol = bundle_spline(m0, obs, cal.R, cal.t, smoothness=smoothness)
    prob = SplineProblem(m0, obs, smoothness)
    x0 = np.concatenate([prob.c0, pose_vectors(cal.R, cal.t).ravel()])
    ref = least_squares(prob.residual, x0, jac=lambda x: prob.jacobian(x).toarray(),
                        method="lm", x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=1e-12)
    assert sol.message == "converged"
    assert sol.cost <= ref.cost * (1 + 1e-7)
    if smoothness > 0:
        assert sol.cost >= ref.cost * (1 - 1e-7)
        P = np.einsum("nij,nj->ni", R[obs.image_index], obs.points) + t[obs.image_index]
        e = np.linalg.norm(m.project(P) - prob.spline(ref.x).project(P), axis=1)
        assert np.nanmax(e) < 1e-3                      # px, at the observed points


def test_carried_pose_gives_the_same_held_out_errors():
    """A held-out image posed from another candidate's pose (the knot search's shortcut)
    scores as it does posed afresh (the same reprojection least-squares pose)."""
    cam, ms = scene(noise=0.3, n=8, seed=6)
    obs = Observations.from_matches(ms)
    fit = calibrate(ms, "fisheye", exclude=[obs.image_ids[0]])
    m0 = spline_from_model(fit.model, cam.image_size, 6, obs.pixels, 6)
    sub = spline.subset(obs, np.arange(1, len(obs.image_ids)))
    model = bundle_spline(m0, sub, fit.R, fit.t, smoothness=0.1)[0]
    poses: dict = {}
    first = spline.held_out_errors(fit.model, obs, 0, poses)         # the start: robust pose
    assert 0 in poses and np.isfinite(first).all()
    carried = spline.held_out_errors(model, obs, 0, poses)
    fresh = spline.held_out_errors(model, obs, 0)
    assert np.abs(carried - fresh).max() < 1e-6
    assert not np.allclose(first, fresh, atol=1e-3)                # the candidates differ


def test_the_start_is_the_one_that_predicts_held_out_images_best():
    """pick_start scores each start by its inner folds' held-out images: on a wide fisheye
    the pinhole start predicts far worse and is never kept; the folds it returns are the
    kept start's (refitted on each fold's training images alone)."""
    _, ms = scene("fisheye", noise=0.3, seed=2)
    obs = Observations.from_matches(ms, ())
    scored = Observations.from_matches(ms, (), weighted=False)
    name, folds = spline.pick_start(obs, scored, ms.image_size, ("pinhole", "fisheye"))
    assert name == "fisheye"
    assert len(folds) == spline.INNER_FOLDS
    assert all(f[3] is not None and f[3].model.name == "fisheye" for f in folds)
    with pytest.raises(CalibrationError, match="no parametric start"):
        spline.pick_start(obs, scored, ms.image_size, ("no-such-model",))
