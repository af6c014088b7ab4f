"""Model conversion: a parametric fit to a generic model recovers the true camera; a
non-central source reports a large error and why."""
from __future__ import annotations

import numpy as np
import pytest

from core.convert import ConversionError, convert_model
from core.models import FisheyeModel, GenericModel
from core.sim.cameras import make_camera
from core.synth import rotation_ypr


def _generic_of(cam, step=10.0, R=np.eye(3), c=np.zeros(3)):
    """Generic central model holding ``cam``'s exact rays at a pixel grid, expressed in
    a frame where the camera sits at ``c`` with axes ``R`` (X_frame = c + R X_cam)."""
    w, h = cam.image_size
    uu, vv = np.meshgrid(np.arange(0, w, step), np.arange(0, h, step))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    _, d = cam.unproject(px)
    k = np.isfinite(d).all(axis=1)
    return GenericModel(px[k], np.tile(c, (k.sum(), 1)), d[k] @ R.T, image_size=(w, h),
                        kind="central", center=c)


@pytest.mark.parametrize("truth", [
    make_camera("fisheye", image_size=(640, 480), seed=3),
    FisheyeModel(fx=210.0, fy=209.2, cx=322.4, cy=236.1, k1=0.03, k2=-0.006, k3=0.0011,
                 k4=-0.0001, image_size=(640, 480))], ids=["sim-200deg", "k1-k4"])
def test_generic_fisheye_to_kannala_brandt_recovers_the_truth(truth):
    gen = _generic_of(truth)
    conv = convert_model(gen, "fisheye")
    assert conv.rms_px < 0.01
    assert conv.n_samples > 1000 and conv.warnings == ()
    np.testing.assert_allclose(conv.model.params()[:4], truth.params()[:4], rtol=1e-7)
    np.testing.assert_allclose(conv.model.params()[4:], truth.params()[4:], atol=1e-7)
    np.testing.assert_allclose(conv.R, np.eye(3), atol=1e-8)
    assert conv.error_map.shape == conv.map_pixels.shape[:2]
    _, d = gen.unproject(conv.map_pixels.reshape(-1, 2))         # NaN off the calibrated area
    np.testing.assert_array_equal(np.isfinite(conv.error_map).ravel(), np.isfinite(d).all(axis=1))
    assert np.nanmax(conv.error_map) < 0.05


def test_conversion_recovers_the_camera_frame_of_a_posed_generic_model():
    truth = make_camera("hyperbolic", image_size=(640, 480), seed=1)
    Rg, c = rotation_ypr(25, -40, 15), np.array([3.0, -1.0, 7.0])
    conv = convert_model(_generic_of(truth, R=Rg, c=c), "unified")
    assert conv.rms_px < 0.01
    np.testing.assert_allclose(conv.model.xi, truth.xi, atol=1e-6)
    np.testing.assert_allclose(conv.model.params()[1:5], truth.params()[1:5], rtol=1e-6)
    np.testing.assert_allclose(conv.R, Rg, atol=1e-7)
    np.testing.assert_allclose(conv.center, c, atol=1e-12)


def test_pinhole_with_distortion_from_a_parametric_source():
    truth = make_camera("pinhole", image_size=(640, 480), seed=2)
    conv = convert_model(truth, "pinhole")
    assert conv.rms_px < 1e-6 and conv.excluded_fraction == 0
    np.testing.assert_allclose(conv.model.params(), truth.params(), rtol=1e-6, atol=1e-9)


def test_what_the_conversion_costs_is_reported():
    """A 200° fisheye as a pinhole: the rays ≥ 80° off axis are left out and the fit
    of the rest is poor — both said."""
    conv = convert_model(make_camera("fisheye", image_size=(640, 480)), "pinhole")
    assert conv.excluded_fraction > 0.2
    assert conv.rms_px > 5 and conv.max_px >= conv.rms_px
    text = " ".join(conv.warnings)
    assert "80°" in text and "large fit error" in text


@pytest.mark.slow
@pytest.mark.parametrize("target", ["pinhole", "fisheye"])
def test_noncentral_rig_to_central_reports_a_large_error_and_why(target):
    conv = convert_model(make_camera("rig", image_size=(480, 240)), target, max_samples=600)
    assert conv.rms_px > 10
    assert len(conv.depths) == 3
    assert any("noncentral" in w and "common centre" in w and "depth" in w for w in conv.warnings)


def test_errors():
    with pytest.raises(ConversionError, match="unknown target"):
        convert_model(make_camera("pinhole"), "division")
