"""Parametric baselines (pinhole, Kannala–Brandt fisheye, unified) against simulator truth."""
import numpy as np
import pytest

from core.calib.compare import compare_models, recommend
from core.calib.errors import CalibrationError
from core.calib.parametric import calibrate_parametric
from core.calib.uncertainty import projection_covariance
from core.matches import ImageMatches, MatchSet
from core.sim import make_camera, planar_grid, random_poses
from core.sim.scenes import random_board_scene


scene = random_board_scene


CASES = [("pinhole", "pinhole"), ("fisheye", "fisheye"), ("parabolic", "unified"),
         ("hyperbolic", "unified")]


@pytest.mark.parametrize("camera_type,model", CASES[:2])
def test_noise_free_recovery_is_exact(camera_type, model):
    cam = make_camera(camera_type, seed=3)
    ms, R, t = scene(cam, 8, seed=3)
    cal = calibrate_parametric(ms, model)
    assert cal.rms_px() < 1e-6
    names = cal.model.param_names
    got = dict(zip(names, cal.model.params()))
    want = dict(zip(cam.param_names, cam.params()))
    for n in names:
        assert got[n] == pytest.approx(want[n], rel=1e-6, abs=1e-7), n
    for k in range(len(R)):
        Rk, tk = cal.pose(f"grid{k:02d}")
        assert np.abs(Rk - R[k]).max() < 1e-7 and np.abs(tk - t[k]).max() < 1e-7


@pytest.mark.slow
@pytest.mark.parametrize("camera_type", ["hyperbolic"])
def test_unified_noise_free_fit_reproduces_the_projection(camera_type):
    """ξ, focal length and k1 trade off along a flat valley (Mei's model): the
    refinement (bounded to 300 evaluations) ends on the valley floor, so parameters
    are not compared one by one (nor is the camera frame, which tilts with them)."""
    cam = make_camera(camera_type, seed=3)
    ms, R, t = scene(cam, 6, seed=3)
    cal = calibrate_parametric(ms, "unified")
    assert cal.rms_px() < 0.02
    assert cal.p95_px() < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("xi", [0.6, 1.5])
def test_unified_recovers_a_xi_far_from_the_parabolic_start(xi):
    """Noise-free unified data with a ξ that a start at ξ = 1 misses (it ends in the
    ξ–focal–k1 valley at 1.5 px for ξ = 1.5, at 0.03 px for ξ = 0.6): the ξ scan of the
    start and the refinement of each start recover the camera exactly."""
    fov = min(220.0, 2 * np.degrees(np.arccos(-min(xi, 1 / xi))) - 10)
    cam = make_camera("hyperbolic", seed=3, xi=xi, fov_deg=fov)
    ms, R, t = scene(cam, 8, seed=3)
    cal = calibrate_parametric(ms, "unified")
    assert cal.rms_px() < 1e-6
    got = dict(zip(cal.model.param_names, cal.model.params()))
    for n, want in zip(cam.param_names, cam.params()):
        assert got[n] == pytest.approx(want, rel=1e-6, abs=1e-7), n


def test_lm_jacobians_match_finite_differences():
    """The analytic ∂pixels/∂points and ∂pixels/∂params the bundle adjustment uses."""
    rng = np.random.default_rng(4)
    P = rng.normal(size=(40, 3)) * [0.5, 0.5, 0.2] + [0, 0, 1.5]
    cams = [make_camera("pinhole", seed=2, k3=0.001, p1=0.001, p2=-0.002),
            make_camera("fisheye", seed=2, fov_deg=170.0),
            make_camera("hyperbolic", seed=2).with_params(
                [0.8, 300, 305, 320, 240, -0.05, 0.01, 0.001, -0.001, 0.7])]
    for cam in cams:
        uv, JX, Jp = cam.project_jacobian(P)
        assert np.allclose(uv, cam.project(P), equal_nan=True)
        ok = np.isfinite(uv).all(axis=1)
        assert ok.sum() > 30
        h = 1e-6
        nX = np.stack([(cam.project(P + h * e) - cam.project(P - h * e)) / (2 * h)
                       for e in np.eye(3)], axis=-1)
        p0 = cam.params()
        steps = h * np.maximum(1.0, np.abs(p0))
        nP = np.stack([(cam.with_params(p0 + s * e).project(P) - cam.with_params(p0 - s * e)
                        .project(P)) / (2 * s) for s, e in zip(steps, np.eye(len(p0)))], axis=-1)
        assert np.allclose(JX[ok], nX[ok], rtol=1e-5, atol=1e-5 * np.abs(nX[ok]).max()), cam.name
        assert np.allclose(Jp[ok], nP[ok], rtol=1e-5, atol=1e-5 * np.abs(nP[ok]).max()), cam.name


@pytest.mark.parametrize("camera_type,model", [("pinhole", "pinhole"), ("fisheye", "fisheye")])
def test_noise_rms_matches_statistical_expectation(camera_type, model):
    sigma = 0.5
    cam = make_camera(camera_type, seed=5)
    ms, _, _ = scene(cam, 12, noise=sigma, seed=5)
    cal = calibrate_parametric(ms, model)
    n = 2 * cal.n_observations()
    p = len(cal.model.params()) + 6 * len(cal.image_ids)
    expected = sigma * np.sqrt(2 * (1 - p / n))  # RMS of the pixel distance
    assert cal.rms_px() == pytest.approx(expected, rel=0.10)


@pytest.mark.slow
def test_pinhole_cannot_image_a_200_degree_fisheye_but_fisheye_can():
    cam = make_camera("fisheye", seed=1)
    ms, _, _ = scene(cam, 8, noise=0.2, seed=1)
    fish = calibrate_parametric(ms, "fisheye")
    assert fish.rms_px() < 0.35
    try:
        pin = calibrate_parametric(ms, "pinhole")
    except CalibrationError:
        return
    assert pin.rms_px() > 3 * fish.rms_px()


@pytest.mark.slow
def test_comparison_recommends_the_simplest_adequate_model():
    cam = make_camera("pinhole", seed=2)
    ms, _, _ = scene(cam, 6, noise=0.3, seed=2)
    cmp = compare_models(ms, ("pinhole", "fisheye", "unified"))
    assert {r["model"] for r in cmp.rows} == {"pinhole", "fisheye", "unified"}
    by = {r["model"]: r for r in cmp.rows}
    for r in cmp.rows:
        assert r["cv_rms_px"] >= r["rms_px"] * 0.9  # held-out error is not below the fit
        assert r["n_observations"] == ms.n_observations()
    assert cmp.recommended == "pinhole", cmp.reason
    assert by["pinhole"]["cv_rms_px"] < 0.6


def cv_row(model, cv, n_params, **kw):
    """A cross-validated report row: every fold calibrated, every test observation predicted."""
    return {"model": model, "cv_rms_px": cv, "n_params": n_params, "cv_coverage": 1.0,
            "cv_failed_folds": 0, **kw}


def test_recommend_prefers_simpler_within_tolerance_and_says_why():
    rows = [cv_row("generic-central", 0.51, 900), cv_row("generic-noncentral", 0.50, 1800)]
    name, reason = recommend(rows)
    assert name == "generic-central" and "fewer parameters" in reason
    rows[0]["cv_rms_px"] = 0.70
    assert recommend(rows)[0] == "generic-noncentral"


def test_recommend_names_a_better_fit_it_could_not_cross_validate():
    import numpy as np

    rows = [cv_row("unified", 3.5, 57, rms_px=3.3),
            {"model": "generic-axial", "cv_rms_px": np.nan, "rms_px": 0.2, "n_params": 262}]
    name, reason = recommend(rows)
    assert name == "unified"
    assert "not cross-validated" in reason and "generic-axial (RMS 0.2 px)" in reason
    rows[1]["rms_px"] = 2.0
    assert "not cross-validated" not in recommend(rows)[1]


def test_a_model_skipping_the_hard_test_observations_is_not_credited():
    """The axial model has no prediction for the worst observation: it counts at the
    penalty in its cv_rms_px, and with 3 of 4 predicted it is not eligible."""
    import numpy as np

    from core.calib.compare import CV_CAP, cv_score

    nan = np.nan
    central = cv_score({"a": np.array([0.4, 0.5, 2.0]), "b": np.array([0.5])})
    axial = cv_score({"a": np.array([0.45, 0.55, nan]), "b": np.array([0.6])})
    assert axial["cv_coverage"] == pytest.approx(0.75) and central["cv_coverage"] == 1.0
    assert axial["cv_penalty_px"] == pytest.approx(CV_CAP * 0.55)
    assert axial["cv_rms_px"] > central["cv_rms_px"]
    rows = [cv_row("generic-central", central["cv_rms_px"], 900),
            cv_row("generic-axial", axial["cv_rms_px"] / 10, 1200,
                   cv_coverage=axial["cv_coverage"])]
    name, reason = recommend(rows)
    assert name == "generic-central" and "generic-axial predicts only 75.0 %" in reason


def test_common_cv_rms_caps_a_few_gross_predictions():
    """One gross prediction (an edge ray on three close points) does not outweigh 99
    better ones: errors are capped at CV_CAP × the pooled median."""
    import numpy as np

    from core.calib.compare import CV_CAP, common_cv_rms

    a = np.full(100, 0.5)
    a[7] = 20.0
    cvs = {"generic-axial": {"errors": {"g": a}},
           "generic-noncentral": {"errors": {"g": np.full(100, 0.6)}}}
    common = common_cv_rms(cvs)
    cap = CV_CAP * 0.6                        # median of the pooled 200 errors
    assert common["generic-axial"] == pytest.approx(np.sqrt((99 * 0.25 + cap ** 2) / 100))
    assert common["generic-noncentral"] == pytest.approx(0.6)
    assert common["generic-axial"] < common["generic-noncentral"] < np.sqrt(np.mean(a ** 2))


@pytest.mark.slow
def test_uncertainty_map_agrees_with_monte_carlo():
    """Spread of projections over 50 noise draws vs the predicted covariance (±20 %)."""
    sigma = 0.5
    cam = make_camera("pinhole", seed=7)
    ids, X = planar_grid(8, 6, 0.1)
    R, t = random_poses(cam, X, 6, seed=7, min_visible=1.0)
    clean = [cam.project(X @ R[k].T + t[k]) for k in range(6)]
    probe_px = np.array([[160.0, 120.0], [320.0, 240.0], [480.0, 330.0]])
    o, d = cam.unproject(probe_px)
    probe = o + d
    rng = np.random.default_rng(0)
    proj, predicted = [], []
    for draw in range(50):
        ms = MatchSet(target="sim", image_size=cam.image_size)
        for k in range(6):
            ms.add_image(ImageMatches.new(f"g{k}", clean[k] + sigma * rng.standard_normal(clean[k].shape), ids, X))
        cal = calibrate_parametric(ms, "pinhole")
        proj.append(cal.model.project(probe))
        S = projection_covariance(cal.model, cal.record.covariance, probe)
        predicted.append(np.sqrt(np.trace(S, axis1=1, axis2=2)))
    proj = np.array(proj)
    mc = np.sqrt(((proj - proj.mean(axis=0)) ** 2).sum(axis=2).mean(axis=0))
    pred = np.mean(predicted, axis=0)  # each draw's own prediction, averaged
    np.testing.assert_allclose(mc, pred, rtol=0.2)


def test_too_few_images_is_a_clear_error():
    cam = make_camera("pinhole")
    ms, _, _ = scene(cam, 1)
    with pytest.raises(CalibrationError, match="at least 2 images"):
        calibrate_parametric(ms, "pinhole")
