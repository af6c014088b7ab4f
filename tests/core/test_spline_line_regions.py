"""Smooth line models over the regions of a rig recorded as one image (a stereo pair side
by side): the regional model (core.models.spline_lines), the region rule
(core.calib.image_regions) and the regional calibration (core.calib.spline_axial)."""
import numpy as np
import pytest

from benchmarks.smooth_line_models import held_out_rms, true_held_out
from core.calib.errors import CalibrationError
from core.calib.image_regions import find_regions, parse_regions
from core.calib.parametric import Observations
from core.calib.result import Calibration
from core.calib.spline_axial import calibrate_spline_lines
from core.models import ModelError, model_from_dict
from core.models.spline_lines import SplineAxialModel, SplineNoncentralModel
from test_spline_lines import FISH, SIZE, random_model, scene
def regional_model(kind, seed=0):
    """A line model of two regions (the image's halves) whose fields differ."""
    rng = np.random.default_rng(seed)
    regions = parse_regions("2x1", SIZE)
    D = 0.02 * rng.standard_normal((2, 7, 5, 3))
    D[1] += (0.3, 0.0, 0.0)                                 # the right half looks elsewhere
    O = 0.3 * rng.standard_normal((2, 7, 5, 1 if kind == "axial" else 3))
    if kind == "axial":
        return SplineAxialModel(FISH, D, O, SIZE, (1, 0.2, 0), regions)
    return SplineNoncentralModel(FISH, D, O, SIZE, regions)


@pytest.mark.parametrize("kind", ["axial", "noncentral"])
def test_a_regional_model_projects_to_the_image_nearest_the_observed_pixel(kind, tmp_path):
    from core.io.model_io import load_model, save_model

    m = regional_model(kind)
    assert m.regions == ((-0.5, -0.5, 319.5, 479.5), (319.5, -0.5, 639.5, 479.5))
    rng = np.random.default_rng(1)
    px = rng.uniform([0, 0], [SIZE[0] - 1, SIZE[1] - 1], (1000, 2))
    o, d = m.unproject(px)
    X = o + rng.uniform(2, 30, (len(px), 1)) * d
    assert np.abs(m.project(X, near=px + 2) - px).max() < 1e-6
    assert np.abs(m.project_observed(X, px) - px).max() < 1e-6
    back = load_model(save_model(tmp_path / "m.json", m))
    assert type(back) is type(m) and back.to_dict() == m.to_dict()
    old = {k: v for k, v in random_model(kind).to_dict().items()}
    assert "regions" not in old and model_from_dict(old).regions == ()   # a file before regions
    with pytest.raises(ModelError, match="overlap"):
        SplineNoncentralModel(FISH, np.zeros((2, 7, 5, 3)), np.zeros((2, 7, 5, 3)), SIZE,
                              ((-0.5, -0.5, 400, 479.5), (300, -0.5, 639.5, 479.5)))


def test_regions_are_parsed_and_bad_ones_refused():
    assert parse_regions(None, SIZE) is None and parse_regions("auto", SIZE) is None
    assert parse_regions("1x1", SIZE) == () == parse_regions("none", SIZE)
    assert parse_regions("1x2", SIZE) == ((-0.5, -0.5, 639.5, 239.5), (-0.5, 239.5, 639.5, 479.5))
    with pytest.raises(CalibrationError, match="regions"):
        parse_regions("two", SIZE)


def training_obs(camera, seed):
    _, sc, test = scene(camera, noise=0.3, seed=seed)
    obs = Observations.from_matches(sc.matches, test)
    return obs.pixels, obs.points, obs.image_index


@pytest.mark.parametrize("camera, seed, edges", [("stereo", 1, [319.5]), ("stereo", 2, [319.5]),
                                                 ("rig", 1, [212.5, 425.5])])
def test_the_region_rule_finds_a_rigs_seams(camera, seed, edges):
    """14 chessboards, σ 0.3 px: the tiles' borders (the simulator's, unknown to the rule)
    found within 2 px (no corner lies between the found and the true border)."""
    regions = find_regions(*training_obs(camera, seed), SIZE)
    assert len(regions) == len(edges) + 1
    assert all(r[1] == -0.5 and r[3] == 479.5 for r in regions)          # side by side
    found = sorted(r[0] for r in regions)[1:]
    assert np.abs(np.array(found) - edges).max() <= 2.0


@pytest.mark.parametrize("camera", ["pinhole", "spherical", "pushbroom"])
def test_the_region_rule_finds_no_seam_in_a_single_camera(camera):
    assert find_regions(*training_obs(camera, 1), SIZE) == ()


def test_the_stereo_pair_predicts_held_out_boards_as_the_true_camera():
    """The simulated stereo pair seen as one axial camera (14 + 6 chessboards, σ 0.3 px):
    its regions found from the data, each a line field started from a pinhole fit (6
    knots, smoothness 0.001), the held-out boards predicted within 15 % of the true
    cameras at the true poses (measured 1.099 ×, seed 2 1.087 ×; one field over both
    tiles: 175 px)."""
    cam, sc, test = scene("stereo", noise=0.3)
    cal = calibrate_spline_lines(sc.matches, "axial", exclude=test, knots=6, smoothness=0.001,
                                 starts=("pinhole",))
    assert len(cal.model.regions) == 2 and cal.record.start.startswith("regional")
    assert held_out_rms(cal.model, sc.matches, test) < 1.15 * true_held_out(cam, sc, test)
    back = Calibration.from_dict(cal.to_dict())
    assert back.model.regions == cal.model.regions


def test_generic_axial_leaves_out_an_unposable_stereo_board_with_a_warning():
    """Issue 13: on the sparse stereo chessboards the per-pixel axial pipeline once ended
    ("a grid has fewer than 3 observations on calibrated rays"); now every board it
    cannot pose is named in a warning and the calibration goes on."""
    from core.calib.chain import calibrate_generic

    _, sc, test = scene("stereo", noise=0.3)
    cal = calibrate_generic(sc.matches, "axial", exclude=test)
    left_out = set(sc.matches.ids()) - set(test) - set(cal.image_ids)
    assert len(cal.image_ids) >= 10
    assert all(any(i in w for w in cal.warnings) for i in left_out)
