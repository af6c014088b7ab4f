"""Affine self-calibration from translations only (docs/algorithms.md §8): the
constructive algorithm is exact up to a 3×3 transform on noise-free flow curves."""
import numpy as np
import pytest

from core.geometry import unit
from core.selfcal import SelfCalibrationError, self_calibrate_flow
from core.selfcal.flow_affine import solve_affine
from core.sim import make_camera
from core.sim.flow_truth import affine_flows, ray_errors

TS = unit(np.array([[0.1, 0.05, 1], [0.5, 0.1, 1], [-0.2, 0.4, 1], [0.05, -0.35, 1]]))


def _with_diagonal(ts):
    """A fifth translation towards the diagonal point (t1 × t2) × (t3 × t4)."""
    y = unit(np.cross(np.cross(ts[0], ts[1]), np.cross(ts[2], ts[3])))
    return np.vstack([ts, y if y[2] > 0 else -y])


@pytest.mark.parametrize("typ", ["pinhole", "fisheye", "parabolic"])
def test_four_general_translations_close_on_their_quadrangle(typ):
    """4 FOEs + 3 diagonal points, then no flow curve has 2 known directions that is new."""
    cam = make_camera(typ, seed=1)
    with pytest.raises(SelfCalibrationError, match="closes after 7 directions"):
        solve_affine(affine_flows(cam, TS, passes=2, seed=0))


@pytest.mark.parametrize("typ", ["fisheye", "parabolic"])
def test_the_construction_grows_with_a_fifth_translation_and_stays_exact(typ):
    cam = make_camera(typ, seed=2)
    flows = affine_flows(cam, _with_diagonal(TS), passes=3, seed=0)
    res = self_calibrate_flow(flows, cam.image_size)
    assert res.ambiguity == "affine" and res.model is None
    assert any("3×3" in w for w in res.warnings)
    assert len(res.pixels) > 100
    err = ray_errors(cam, res.pixels, res.directions, "affine")
    assert err.max() < 1e-6
    # a 3×3 transform is needed: the best rotation alone does not fit
    assert np.median(ray_errors(cam, res.pixels, res.directions, "rotation")) > 1e-2
    assert res.report()["ambiguity"] == "affine"


def test_noise_degrades_gracefully():
    cam = make_camera("fisheye", seed=3)
    flows = affine_flows(cam, _with_diagonal(TS), passes=3, noise_px=0.1, seed=1)
    res = solve_affine(flows, tol_px=0.5)
    err = ray_errors(cam, res.pixels, res.directions, "affine")
    assert len(err) > 50 and np.median(err) < np.radians(1.0)


def test_fewer_than_four_translations_are_refused():
    cam = make_camera("fisheye", seed=1)
    flows = affine_flows(cam, TS, seed=0)[:3]
    with pytest.raises(SelfCalibrationError, match="needs 4 translations"):
        solve_affine(flows)
