"""Metric self-calibration from two rotations + a translation (docs/algorithms.md §8):
exact on noise-free simulated flow curves, graceful with noise; the corrected α/h relation."""
import math

import numpy as np
import pytest

from core.selfcal import SelfCalibrationError, self_calibrate_flow
from core.selfcal.flow_metric import alpha_h_from_ellipse, fit_ellipse, solve_metric
from core.sim import make_camera
from core.sim.flow_truth import metric_flows, ray_errors

# (camera type, options, largest cone about axis 1 in degrees)
CAMERAS = {
    "pinhole": ("pinhole", {"fov_deg": 90, "k1": 0.0, "k2": 0.0}, 34),
    "pinhole-distorted": ("pinhole", {"fov_deg": 90}, 34),
    "fisheye": ("fisheye", {}, 75),
    "parabolic": ("parabolic", {}, 75),
}


def _truth_alpha(a1, a2):
    return math.acos(float(np.clip(a1 @ a2, -1, 1)))


@pytest.mark.parametrize("name", list(CAMERAS))
def test_noise_free_recovery_is_exact_up_to_a_rotation(name):
    typ, opts, cone = CAMERAS[name]
    cam = make_camera(typ, seed=4, **opts)
    (r1, r2, tr), a1, a2 = metric_flows(cam, math.radians(20), max_cone=math.radians(cone), seed=0)
    res = self_calibrate_flow([r1, r2, tr], cam.image_size)
    assert res.ambiguity == "rotation" and res.model is not None and not res.warnings
    err = ray_errors(cam, res.pixels, res.directions)
    assert len(err) > 500 and err.max() < 1e-6
    assert res.alpha == pytest.approx(_truth_alpha(a1, a2), abs=1e-9)
    assert res.thetas == pytest.approx({"rot1": math.radians(4), "rot2": math.radians(5)}, abs=1e-9)
    # pixels beyond the rotation-1 curves come from the axis-2 cones
    far = np.linalg.norm(res.pixels - r1.centre, axis=1) > max(
        np.linalg.norm(c.pixels - r1.centre, axis=1).max() for c in r1.curves)
    assert far.sum() > 20
    # the model interpolates between the calibrated rays
    mid = (res.pixels[1:200] + res.pixels[2:201]) / 2
    _, d = res.model.unproject(mid)
    ok = np.isfinite(d).all(axis=1)
    assert ok.mean() > 0.8
    assert np.median(ray_errors(cam, mid[ok], d[ok])) < 1e-3


def test_theta_from_the_hop_counts_when_the_motion_does_not_state_it():
    cam = make_camera("fisheye", seed=1)
    (r1, r2, tr), a1, a2 = metric_flows(cam, math.radians(15), max_cone=math.radians(60), seed=1)
    r1 = type(r1)(r1.name, r1.kind, r1.curves, r1.centre, None)
    r2 = type(r2)(r2.name, r2.kind, r2.curves, r2.centre, None)
    res = solve_metric(r1, r2, [tr])
    assert res.theta1 == pytest.approx(math.radians(4), abs=1e-12)
    assert res.theta2 == pytest.approx(math.radians(5), abs=1e-9)   # from the crossings' rays
    assert res.alpha == pytest.approx(_truth_alpha(a1, a2), abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noise_degrades_gracefully(seed):
    cam = make_camera("fisheye", seed=seed)
    (r1, r2, tr), a1, a2 = metric_flows(cam, math.radians(20), max_cone=math.radians(60),
                                         noise_px=0.3, seed=seed)
    res = self_calibrate_flow([r1, r2, tr], cam.image_size)
    err = ray_errors(cam, res.pixels, res.directions)
    assert np.sqrt(np.mean(err ** 2)) < math.radians(1.0)
    assert abs(res.alpha - _truth_alpha(a1, a2)) < math.radians(0.5)


def test_corrected_alpha_h_relation_not_the_printed_one():
    """2 r_a = h tan 2α and d = h tan α. The thesis prints 2 r_a / h = (d/h) / (1 − (d/h)²),
    which is off by a factor 2: r_a / h = (d/h) / (1 − (d/h)²) holds."""
    alpha, h = math.radians(17.0), 2.5
    d, r_a = h * math.tan(alpha), h * math.tan(2 * alpha) / 2
    got_alpha, got_h = alpha_h_from_ellipse(r_a, d)
    assert got_alpha == pytest.approx(alpha, abs=1e-12) and got_h == pytest.approx(h, rel=1e-12)
    x = d / h
    assert r_a / h == pytest.approx(x / (1 - x * x), rel=1e-12)        # corrected form
    assert 2 * r_a / h != pytest.approx(x / (1 - x * x), rel=1e-3)     # printed form fails
    # solving the printed form for α instead gives a wrong angle
    printed_t2 = 1 - d / (2 * r_a)
    assert abs(math.atan(math.sqrt(printed_t2)) - alpha) > math.radians(5)


def test_ellipse_fit_reads_the_semi_axes():
    t = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    c, ang = np.array([0.3, -0.2]), 0.4
    R = np.array([[math.cos(ang), -math.sin(ang)], [math.sin(ang), math.cos(ang)]])
    pts = c + np.column_stack([2.0 * np.cos(t), 0.7 * np.sin(t)]) @ R.T
    centre, axes, rms = fit_ellipse(pts)
    assert np.allclose(centre, c, atol=1e-9) and np.allclose(axes, [2.0, 0.7], atol=1e-9)
    assert rms < 1e-9
    with pytest.raises(SelfCalibrationError, match="not an ellipse"):
        fit_ellipse(np.column_stack([t, t ** 2 - 1]))


def test_inconsistent_ellipse_is_refused():
    with pytest.raises(SelfCalibrationError, match="inconsistent"):
        alpha_h_from_ellipse(0.5, 0.8)


def test_open_chains_longer_than_a_turn_are_cut_to_their_middle():
    """A chain that missed its closure and ran on past one turn overlaps itself (false
    chords of ~0°): cut to its middle (n − 1) Θ < 2π; closed chains and rotations of
    unknown Θ unchanged."""
    from dataclasses import replace

    from core.selfcal.flow_curves import FlowCurve
    from core.selfcal.flow_metric import one_turn
    cam = make_camera("fisheye", seed=4)
    (r1, _, _), _, _ = metric_flows(cam, math.radians(20), seed=0)      # Θ₁ = 4°: N = 90
    closed = next(c for c in r1.curves if c.closed)
    long_open = FlowCurve(np.vstack([closed.pixels] * 2 + [closed.pixels[:20]]), "rot1")
    flow = replace(r1, curves=(closed, long_open))
    cut = one_turn(flow)
    assert cut.curves[0] is closed
    got = cut.curves[1].pixels
    assert len(got) == 90 and (len(got) - 1) * r1.theta < 2 * math.pi
    np.testing.assert_array_equal(got, long_open.pixels[55:145])          # the middle of 200
    assert one_turn(replace(flow, theta=None, curves=(long_open,))).curves[0] is long_open
