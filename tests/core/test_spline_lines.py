"""The smooth axial and non-central line models (core.models.spline_lines) and their
calibration (core.calib.spline_axial) against the simulator's ground truth."""
import numpy as np
import pytest

from benchmarks.smooth_line_models import ray_to_truth, true_held_out
from core.calib.compare import MODELS, calibrate, n_params, pose_with_frozen_model
from core.calib.errors import CalibrationError
from core.calib.parametric import Observations
from core.calib.result import Calibration
from core.calib.spline import fit_start, held_out_errors
from core.calib.spline_axial import calibrate_spline_lines, cv_grid, line_folds
from core.calib.spline_axial_bundle import LinesProblem
from core.calib.spline_axial_start import lines_from_start
from core.models import FisheyeModel, ModelError, model_from_dict
from core.models.spline_lines import SplineAxialModel, SplineNoncentralModel
from core.sim import make_camera, observe_sparse, planar_grid, random_poses

SIZE = (640, 480)
FISH = FisheyeModel(fx=200, fy=200, cx=319.5, cy=239.5, k1=0.01, k2=0, k3=0, k4=0, image_size=SIZE)


def scene(camera, noise=0.0, n=20, seed=1):
    cam = make_camera(camera, image_size=SIZE, seed=seed)
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(cam, pts, n, seed=seed)
    sc = observe_sparse(cam, ids, pts, R, t, noise_px=noise, seed=seed)
    return cam, sc, sorted(im.image_id for im in sc.matches.accepted())[14:]


def random_model(kind, seed=0):
    rng = np.random.default_rng(seed)
    D = 0.02 * rng.standard_normal((7, 9, 3))
    if kind == "axial":
        return SplineAxialModel(FISH, D, 0.3 * rng.standard_normal((7, 9, 1)), SIZE, (1, 0.2, 0))
    return SplineNoncentralModel(FISH, D, 0.3 * rng.standard_normal((7, 9, 3)), SIZE)


@pytest.mark.parametrize("kind", ["axial", "noncentral"])
def test_project_inverts_unproject_and_the_description_round_trips(kind):
    m = random_model(kind)
    rng = np.random.default_rng(1)
    px = rng.uniform([0, 0], [SIZE[0] - 1, SIZE[1] - 1], (2000, 2))
    o, d = m.unproject(px)
    X = o + rng.uniform(2, 30, (len(px), 1)) * d
    assert np.abs(m.project(X) - px).max() < 1e-6
    assert np.abs(m.project(X, near=px + 3) - px).max() < 1e-6
    assert np.isnan(m.unproject(np.array([[-5.0, 10.0]]))[1]).all()
    back = model_from_dict(m.to_dict())
    assert type(back) is type(m) and back.to_dict() == m.to_dict()
    if kind == "axial":                                        # origins on the axis
        assert np.abs(np.cross(o, m.axis)).max() < 1e-12


@pytest.mark.parametrize("bad", [{"dcoeffs": np.zeros((3, 9, 3))}, {"ocoeffs": np.zeros((7, 9, 2))},
                                 {"dcoeffs": np.full((7, 9, 3), np.nan)}])
def test_bad_models_are_refused(bad):
    kw = {"base": FISH, "dcoeffs": np.zeros((7, 9, 3)), "ocoeffs": np.zeros((7, 9, 3)),
          "image_size": SIZE, **bad}
    with pytest.raises(ModelError):
        SplineNoncentralModel(**kw)


@pytest.mark.parametrize("kind", ["axial", "noncentral"])
def test_bundle_jacobian_is_the_derivative_of_its_residual(kind):
    _, sc, _ = scene("spherical", noise=0.3, n=6)
    obs = Observations.from_matches(sc.matches)
    _, start, R, t, _ = fit_start(obs, SIZE)
    rng = np.random.default_rng(0)
    m = lines_from_start(start, SIZE, 5, kind)
    m = m.with_coeffs(0.01 * rng.standard_normal(m.dcoeffs.shape),
                      0.1 * rng.standard_normal(m.ocoeffs.shape),
                      (0.1, 0.2, 1.0) if kind == "axial" else None)
    P = LinesProblem(m, obs, R, t, 0.1)
    x = P.x0(R, t) + 1e-3 * rng.standard_normal(P.x0(R, t).size)
    J = P.jacobian(x).toarray()
    h = 1e-6
    cols = rng.choice(x.size, 40, replace=False)
    Jn = np.stack([(P.residual(x + h * e) - P.residual(x - h * e)) / (2 * h)
                   for e in np.eye(x.size)[cols]], axis=1)
    assert np.abs(J[:, cols] - Jn).max() < 1e-5 * np.abs(Jn).max()


@pytest.mark.parametrize("camera, kind", [("hyperbolic-offaxis", "noncentral"),
                                          ("spherical", "axial")])
def test_noise_free_cameras_are_recovered(camera, kind):
    """The line field reproduces a mirror's rays (not a spline: its smooth approximation)
    to far below any corner noise, on the held-out boards too, and its lines lie within
    1e-3 × the depth of the true ones at the boards' depths (10 and 25 units; a mirror
    compresses the scene, 1 mrad is about 0.1 px here)."""
    cam, sc, test = scene(camera)
    cal = calibrate_spline_lines(sc.matches, kind, exclude=test, knots=6, smoothness=0.0)
    assert cal.rms_px() < 0.01
    obs = Observations.from_matches(sc.matches)
    held = held_out_errors(cal.model, obs, obs.image_ids.index(test[0]))
    assert np.sqrt(np.mean(held ** 2)) < 0.02
    dist = ray_to_truth(cal.model, cam, np.concatenate([sc.matches[i].active()[0] for i in test]))
    assert np.median(dist) < 25e-3


@pytest.mark.slow
def test_a_pushbroom_is_recovered_from_the_linear_start():
    """The central start cannot reach a pushbroom (origins 16 units apart): the per-pixel
    pipeline's rays start it."""
    cam, sc, test = scene("pushbroom")
    cal = calibrate_spline_lines(sc.matches, "axial", exclude=test, knots=6, smoothness=0.0)
    assert cal.record.start == "linear axial"
    assert cal.rms_px() < 0.05
    dist = ray_to_truth(cal.model, cam, np.concatenate([sc.matches[i].active()[0] for i in test]))
    assert np.median(dist) < 5e-3


@pytest.mark.slow
def test_the_chosen_model_predicts_as_well_as_the_truth(monkeypatch):
    """σ 0.3 px, 14 boards of the off-axis hyperbolic mirror: the candidate the inner CV
    chooses predicts the held-out boards within 10 % of the true camera at the true poses.
    The candidates are kept few here (no correction, 4 and 6 knots, smoothness 0.01, the
    start pick_start keeps on this scene given: the ``compared`` fixture's tests check that
    choice); the full search, and the spherical mirror's and the pushbroom's rows, are
    benchmarks/smooth_line_models.py's (the spherical mirror's held-out pose fault is
    guarded by test_a_line_model_at_its_base_predicts_held_out_boards_as_the_base)."""
    import core.calib.spline_axial as sa

    cam, sc, test = scene("hyperbolic-offaxis", noise=0.3)
    monkeypatch.setattr(sa, "KNOT_CHOICES", (4, 6))
    cal = calibrate_spline_lines(sc.matches, "noncentral", exclude=test, smoothness=0.01,
                                 starts=("unified",))
    assert set(cal.record.cv_curve) == {0, 4, 6}
    e = []
    for i in test:
        px, X = sc.matches[i].active()
        R, t = pose_with_frozen_model(cal.model, px, X)
        e.append(np.linalg.norm(cal.model.project(X @ R.T + t) - px, axis=1))
    assert np.sqrt(np.mean(np.concatenate(e) ** 2)) < 1.1 * true_held_out(cam, sc, test)


def in_unit(ms, scale):
    out = ms.copy()
    for im in out.images.values():
        im.points[:] *= scale
    return out


def test_the_length_unit_does_not_change_the_fit_nor_the_inner_cv():
    """The board in mm and in m: the same px figures (the origin penalty scales with the
    depth, so the problem is the same)."""
    _, sc, test = scene("spherical", noise=0.3, n=12)
    figures = []
    for scale in (1.0, 1e-3):
        ms = in_unit(sc.matches, scale)
        cal = calibrate_spline_lines(ms, "axial", knots=5, smoothness=0.1, starts=("fisheye",))
        obs = Observations.from_matches(ms)
        name, start, R, t, _ = fit_start(obs, SIZE, ("fisheye",))
        folds = line_folds(("central", (start, R, t), None), ms, obs, SIZE, "axial", name, ())
        curve, _ = cv_grid(folds, obs, obs, SIZE, "axial", choices=(5,), smoothness=(0.1,))
        figures.append([cal.rms_px(), *curve.values()])
    assert np.allclose(figures[0], figures[1], rtol=1e-4)


@pytest.fixture(scope="module")
def compared():
    """(calibration, [pick_start's results]): spline-noncentral through the comparison's
    ``calibrate`` on 10 boards of the off-axis hyperbolic mirror at σ 0.3 px, its knots
    searched over the one count 5 at smoothness 0.01 (and "no correction"), with a spy on
    the parametric start's choice: one fit shared by the tests below."""
    import core.calib.spline_axial as sa

    _, sc, _ = scene("hyperbolic-offaxis", noise=0.3, n=10)
    picked = []

    def spy(*args, **kw):
        picked.append(pick_start(*args, **kw))
        return picked[-1]

    pick_start = sa.pick_start
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sa, "pick_start", spy)
        mp.setattr(sa, "KNOT_CHOICES", (5,))
        mp.setattr(sa, "SMOOTHNESS_CHOICES", (0.01,))
        cal = calibrate(sc.matches, "spline-noncentral")
    return cal, picked


def test_the_comparison_offers_both_and_the_calibration_round_trips(compared):
    assert {"spline-axial", "spline-noncentral"} <= set(MODELS)
    cal = compared[0]
    m = cal.model
    assert m.name == "spline-noncentral" and m.kind == "noncentral"
    assert n_params(cal) == m.dcoeffs.size + m.ocoeffs.size + 6 * len(cal.image_ids)
    back = Calibration.from_dict(cal.to_dict())
    assert back.model.to_dict() == m.to_dict()
    assert back.record == cal.record


@pytest.mark.parametrize("kw, match", [({"kind": "central"}, "kind"), ({"knots": 3}, "knots"),
                                       ({"smoothness": -1.0}, "smoothness")])
def test_bad_requests_are_refused(kw, match):
    _, sc, _ = scene("spherical", n=4)
    args = {"kind": "axial", **kw}
    with pytest.raises(CalibrationError, match=match):
        calibrate_spline_lines(sc.matches, args.pop("kind"), **args)


@pytest.fixture(scope="module")
def spherical_base():
    """(scene, held-out ids, the parametric start fitted on the training boards): the
    spherical mirror, noise-free, 14 + 6 boards."""
    _, sc, test = scene("spherical")
    return sc, test, fit_start(Observations.from_matches(sc.matches, test), SIZE)[1]


@pytest.mark.parametrize("kind", ["axial", "noncentral"])
def test_a_line_model_at_its_base_predicts_held_out_boards_as_the_base(kind, spherical_base):
    """Zero fields: the line model's rays are its central base's; a held-out board posed
    with it frozen gets the base's errors. Nearly central rays made the non-central pose
    ill-conditioned: on this scene one far board was posed 4 units off, 3.8 px RMS."""
    sc, test, base = spherical_base
    m = lines_from_start(base, SIZE, 4, kind)
    scored = Observations.from_matches(sc.matches, (), weighted=False)
    for i in test:
        k = scored.image_ids.index(i)
        e_base, e_lines = held_out_errors(base, scored, k), held_out_errors(m, scored, k)
        assert np.sqrt(np.mean(e_base ** 2)) < 0.2
        assert np.abs(e_lines - e_base).max() < 1e-3


def test_the_parametric_start_is_chosen_by_held_out_images(compared):
    """The line models take the parametric start that core.calib.spline.pick_start keeps
    (the inner folds' held-out images), not the lowest in-sample RMS."""
    cal, picked = compared
    assert len(picked) == 1 and cal.record.start in (picked[0][0], "linear noncentral")
    assert cal.model.base.name == picked[0][0]
