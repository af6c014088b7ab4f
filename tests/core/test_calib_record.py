"""The typed record of a calibration (core.calib.record): what a generic run reports,
and its round trip through Calibration.to_dict / from_dict (the session format)."""
import numpy as np
import pytest

from core.calib import ChainRecord, ParametricRecord, calibrate_generic
from core.calib.parametric import calibrate_parametric
from core.calib.result import Calibration
from core.sim import make_camera, observe_sparse, planar_grid, random_poses


@pytest.fixture(scope="module")
def matches():
    cam = make_camera("pinhole", seed=1)
    ids, Q = planar_grid(12, 9, 1.0)
    R, t = random_poses(cam, Q, 5, seed=2, distance=(9.0, 11.0), tilt_deg=(15.0, 35.0))
    return observe_sparse(cam, ids, Q, R, t, noise_px=0.2, seed=3).matches


def test_generic_record_round_trip(matches):
    cal = calibrate_generic(matches, "central")
    rec = cal.record
    assert isinstance(rec, ChainRecord)
    assert rec.kind == rec.requested_kind == "central" and rec.pipeline == "linear central"
    assert rec.reference == cal.image_ids[0] and rec.chain_order == cal.image_ids
    assert rec.overlap.shape == (5, 5) and rec.overlap_ids == tuple(sorted(rec.overlap_ids))
    assert rec.n_rays == len(cal.model.pixels) and rec.n_params > 0 and rec.planar
    back = Calibration.from_dict(cal.to_dict())
    assert back.record.to_dict().keys() == rec.to_dict().keys()
    np.testing.assert_array_equal(back.record.overlap, rec.overlap)
    assert back.record.reference == rec.reference and back.record.flipped == rec.flipped
    assert cal.info["n_rays"] == rec.n_rays and "init_error" not in cal.info


def test_parametric_record_round_trip(matches):
    cal = calibrate_parametric(matches, "pinhole")
    assert isinstance(cal.record, ParametricRecord)
    n = cal.record.n_params
    assert cal.record.covariance.shape == (n, n) and len(cal.record.param_names) == n
    back = Calibration.from_dict(cal.to_dict())
    np.testing.assert_allclose(back.record.covariance, cal.record.covariance, rtol=0, atol=0)
    assert back.record.sigma_px == pytest.approx(cal.record.sigma_px, rel=1e-12)
