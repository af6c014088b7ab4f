"""Honest cross-validation (ARCHITECTURE.md → report JSON): every fold is calibrated from
its training images alone; ``cv_rms_px`` pools every held-out observation, a missing
prediction or a failed fold counting at the stated penalty; a model that failed a fold
or predicts under ``MIN_COVERAGE`` of the test observations is never recommended."""
import numpy as np
import pytest

from core.calib import compare
from core.calib.compare import FOLDS, MIN_COVERAGE, compare_models, cv_score, recommend
from core.calib.errors import CalibrationError
from core.matches import ImageMatches, MatchSet
from core.models.base import ModelError
from core.sim import make_camera, planar_grid, random_poses


def scene(n_grids=6, noise=0.3, seed=2):
    cam = make_camera("pinhole", seed=seed)
    ids, X = planar_grid(9, 6, 0.1)
    R, t = random_poses(cam, X, n_grids, seed=seed, min_visible=1.0)
    rng = np.random.default_rng(seed + 1000)
    ms = MatchSet(target="sim", image_size=cam.image_size)
    for k in range(n_grids):
        q = cam.project(X @ R[k].T + t[k]) + noise * rng.standard_normal((len(X), 2))
        ms.add_image(ImageMatches.new(f"grid{k:02d}", q, ids, X))
    return ms


def fold_of(ms, fold):
    ids = sorted(im.image_id for im in ms.accepted())
    return {i for j, i in enumerate(ids) if j % FOLDS == fold}


@pytest.fixture(scope="module")
def ms():
    return scene()


def test_a_model_that_fails_a_fold_is_not_recommended(ms, monkeypatch):
    """Pinhole data: pinhole (the simplest) wins, unless one of its folds fails — then a
    model that survived every fold is recommended and the report says why."""
    real = compare.calibrate
    broken = fold_of(ms, 2)

    def calibrate(matches, model, **kw):
        if model == "pinhole" and set(kw.get("exclude", ())) == broken:
            raise CalibrationError("simulated failure of this fold")
        return real(matches, model, **kw)

    monkeypatch.setattr(compare, "calibrate", calibrate)
    cmp = compare_models(ms, ("pinhole", "fisheye"), workers=1)   # patched here
    assert cmp.recommended == "fisheye", cmp.reason
    by = {r["model"]: r for r in cmp.rows}
    assert by["pinhole"]["cv_failed_folds"] == 1 and by["fisheye"]["cv_failed_folds"] == 0
    assert by["pinhole"]["cv_coverage"] < 1 - 0.5 / FOLDS       # a fifth of the images lost
    assert "pinhole" in cmp.reason and "fold" in cmp.reason
    assert "pinhole" in cmp.ineligible


def test_a_model_that_predicts_only_the_centre_is_not_recommended(ms, monkeypatch):
    """A model without predictions away from the image centre is not credited with
    skipping the hard observations: coverage below MIN_COVERAGE, and each missing one
    counts at the penalty in its cv_rms_px."""
    real = compare.project_near
    w, h = ms.image_size
    centre = np.array([(w - 1) / 2, (h - 1) / 2])

    def project_near(model, points, near):
        q = real(model, points, near)
        if model.name == "pinhole":
            q[np.linalg.norm(near - centre, axis=1) > 0.3 * w] = np.nan
        return q

    monkeypatch.setattr(compare, "project_near", project_near)
    cmp = compare_models(ms, ("pinhole", "fisheye"), workers=1)   # patched here
    assert cmp.recommended == "fisheye", cmp.reason
    by = {r["model"]: r for r in cmp.rows}
    assert by["pinhole"]["cv_coverage"] < MIN_COVERAGE <= by["fisheye"]["cv_coverage"]
    assert "pinhole" in cmp.ineligible and "%" in cmp.ineligible["pinhole"]
    assert by["pinhole"]["cv_rms_px"] > by["fisheye"]["cv_rms_px"]


def test_a_fold_model_that_cannot_project_counts_as_unpredicted(ms, monkeypatch):
    """A fold's model whose inverse does not exist (e.g. a per-pixel central model fitted
    to a rig, its directions folded) is not an error of the whole comparison: its test
    observations are unpredicted, counted at the penalty, and the model not recommended."""
    real = compare.project_near
    broken = fold_of(ms, 1)
    test_pixels = {tuple(np.round(ms[i].active()[0][0], 6)) for i in broken}

    def project_near(model, points, near):
        if model.name == "pinhole" and tuple(np.round(near[0], 6)) in test_pixels:
            raise ModelError("generic model: its ray directions cannot be charted")
        return real(model, points, near)

    monkeypatch.setattr(compare, "project_near", project_near)
    cmp = compare_models(ms, ("pinhole", "fisheye"), workers=1)   # patched here
    by = {r["model"]: r for r in cmp.rows}
    assert not cmp.failed and by["pinhole"]["cv_failed_folds"] == 0
    assert by["pinhole"]["cv_coverage"] < 1 - 0.5 / FOLDS <= by["fisheye"]["cv_coverage"]
    assert cmp.recommended == "fisheye", cmp.reason


def test_folds_are_independent_of_their_test_images(ms, monkeypatch):
    """Changing only a held-out image's observations changes nothing in that fold's
    calibration: no warm start from a fit that saw the test images."""
    held = sorted(fold_of(ms, 0))[0]
    other = ms.copy()
    im = other[held]
    rng = np.random.default_rng(5)
    other.images[held] = ImageMatches.new(held, im.pixels + rng.normal(0, 4.0, im.pixels.shape),
                                          im.point_ids, im.points)
    real = compare.calibrate

    def run(matches):
        folds = {}

        def calibrate(m, model, **kw):
            cal = real(m, model, **kw)
            if kw.get("exclude"):
                init = kw.get("init")
                assert init is None or set(init.image_ids) <= set(m.ids()) - set(kw["exclude"])
                folds[frozenset(kw["exclude"])] = np.asarray(cal.model.params(), float)
            return cal

        monkeypatch.setattr(compare, "calibrate", calibrate)
        compare_models(matches, ("pinhole",), workers=1)   # patched here
        return folds

    a, b = run(ms), run(other)
    key = frozenset(fold_of(ms, 0))
    assert key in a and key in b
    np.testing.assert_allclose(b[key], a[key], rtol=1e-9, atol=1e-9)
    trained_on_it = frozenset(fold_of(ms, 1))   # a fold that trains on the changed image
    assert not np.allclose(b[trained_on_it], a[trained_on_it], rtol=1e-6, atol=1e-6)


def test_cv_score_pools_every_observation_with_a_penalty_for_the_missing():
    nan = np.nan
    errors = {"a": np.array([0.4, 0.5, nan]), "b": np.array([0.6, 30.0])}
    s = cv_score(errors)
    assert s["cv_coverage"] == pytest.approx(4 / 5)
    penalty = compare.CV_CAP * np.median([0.4, 0.5, 0.6, 30.0])
    assert s["cv_penalty_px"] == pytest.approx(penalty)
    # none rejected: the gross 30 px error counts as it is, the missing one at the penalty
    want = np.sqrt((0.16 + 0.25 + 0.36 + 900.0 + penalty ** 2) / 5)
    assert s["cv_rms_px"] == pytest.approx(want)
    assert np.isnan(cv_score({"a": np.array([nan, nan])})["cv_rms_px"])
    assert cv_score({"a": np.array([nan, nan])})["cv_coverage"] == 0.0


def row(model, cv, n_params, coverage=1.0, failed=0, rms=None):
    return {"model": model, "cv_rms_px": cv, "n_params": n_params, "cv_coverage": coverage,
            "cv_failed_folds": failed, "rms_px": cv * 0.9 if rms is None else rms}


def test_recommend_never_picks_an_ineligible_model_and_says_why():
    rows = [row("pinhole", 0.40, 10, failed=1), row("fisheye", 0.52, 12, coverage=0.95),
            row("unified", 0.60, 11)]
    name, reason = recommend(rows)
    assert name == "unified"
    assert "pinhole" in reason and "1 of 5" in reason
    assert "fisheye" in reason and "95" in reason
    rows[2]["cv_coverage"] = 0.5
    name, reason = recommend(rows)
    assert name is None and "no model" in reason


def test_recommend_decides_on_the_protocol_figure_not_the_capped_one():
    """The capped common-observation figure is secondary: it alone never decides."""
    rows = [row("generic-central", 0.80, 900), row("generic-axial", 0.50, 1200)]
    rows[0]["cv_common_capped_rms_px"], rows[1]["cv_common_capped_rms_px"] = 0.30, 0.50
    assert recommend(rows)[0] == "generic-axial"
