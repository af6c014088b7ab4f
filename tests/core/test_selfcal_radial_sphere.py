"""Central radial self-calibration with rays at and beyond 90° from the axis (simulated
parabolic and hyperbolic catadioptric cameras viewing a plane beside their mirror):
the profile is recovered as ray angles up to the central gauge tan θ ↦ s tan θ —
exactly without noise, gracefully with it — and the model's rays follow it."""
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from core.selfcal import Profile, RadialOptions, SelfCalibrationError, ViewPair, calibrate_at, profile_model
from core.selfcal.radial_profile import gauge
from core.selfcal.radial_refine import refine_central
from core.sim.plane_views import circle_matches, dense_matches, plane_views, radial_camera, true_angles

SIZE = (1024, 768)
AIM = 110.0                                  # the plane beside the mirror
OPTS = RadialOptions(kind="central", ring_width=4.0, min_matches=12, refine=True)


def _scene(kind, seed=1):
    cam, fr = radial_camera(kind, SIZE, (3.0, -2.0))
    return cam, fr, plane_views(cam, fr, 3, seed=seed, aim_deg=AIM)


def _circle_pairs(views):
    radii = np.arange(20.0, 400.0, 12.0) + 1.0
    pairs = []
    for j in (1, 2):
        p, q = circle_matches(views, j, radii, 24, seed=1)
        p2, q2 = circle_matches(views, 0, radii, 24, seed=2, ref=j)
        pairs.append(ViewPair(p, q, q2, p2))
    return pairs


def _dense_pairs(views, noise=0.0, seed=0, step=16.0):
    rng = np.random.default_rng(seed)
    pairs = []
    for j in (1, 2):
        p, q = dense_matches(views, j, step=step)
        q2, p2 = dense_matches(views, 0, step=step, ref=j)
        q, p2 = (x + noise * rng.standard_normal(x.shape) for x in (q, p2))
        pairs.append(ViewPair(p, q, p2, q2))
    return pairs


def _gauge_error_deg(theta, truth) -> float:
    """Max angle error (deg) after the best gauge s (tan θ ↦ s tan θ)."""
    ok = np.isfinite(truth)
    res = minimize_scalar(lambda ls: np.mean((gauge(theta[ok], np.exp(ls)) - truth[ok]) ** 2),
                          bounds=(-8.0, 8.0), method="bounded", options={"xatol": 1e-12})
    return float(np.degrees(np.abs(gauge(theta[ok], np.exp(res.x)) - truth[ok]).max()))


@pytest.mark.parametrize("kind", ["parabolic", "hyperbolic"])
def test_factorisation_exact_beyond_90_degrees(kind):
    cam, fr, views = _scene(kind)
    fit = calibrate_at(_circle_pairs(views), fr.centre, RadialOptions(kind="central"))
    truth = true_angles(cam, fr, fit.profile.radii_px)
    assert np.degrees(truth.min()) < 60 and np.degrees(truth.max()) > 120      # across 90°
    assert np.all(np.diff(fit.profile.theta) > 0)                               # oriented outwards
    assert _gauge_error_deg(fit.profile.theta, truth) < 1e-4
    s = fit.singular_values
    assert s[1] / s[0] < 1e-10 and fit.rms_px < 1e-8 and not fit.warnings


def test_the_tail_division_is_unbounded_at_90_degrees():
    """Why the angles: the thesis's r = tan θ of the same data changes sign across 90°,
    and the circle nearest 90° dwarfs the others."""
    cam, fr, views = _scene("parabolic")
    fit = calibrate_at(_circle_pairs(views), fr.centre, RadialOptions(kind="central"))
    r = np.tan(true_angles(cam, fr, fit.profile.radii_px))
    assert r.min() < 0 < r.max() and np.abs(r).max() > 20 * np.median(np.abs(r))
    rows = np.linalg.norm(fit.K, axis=1)                       # K of central_factor: no circle dominates
    assert np.all(np.isfinite(fit.profile.theta)) and rows.max() < 5 * np.median(rows)


def test_refinement_recovers_centre_and_profile_beyond_90_degrees():
    cam, fr, views = _scene("parabolic")
    pairs = _dense_pairs(views)
    fit = calibrate_at(pairs, fr.centre + (4.0, -3.0), OPTS)                  # 5 px off
    ref = refine_central(pairs, fit.profile, fit.centre)
    truth = true_angles(cam, fr, ref.profile.radii_px)
    assert np.degrees(np.nanmax(truth)) > 120
    assert np.abs(ref.centre - fr.centre).max() < 0.05
    assert _gauge_error_deg(ref.profile.theta, truth) < 0.02
    assert ref.rms_px < 0.02 and ref.inlier_fraction > 0.999


def test_noise_degrades_gracefully_beyond_90_degrees():
    cam, fr, views = _scene("parabolic", seed=2)
    pairs = _dense_pairs(views, noise=0.5, seed=3)
    fit = calibrate_at(pairs, fr.centre + (2.0, -2.0), OPTS)
    ref = refine_central(pairs, fit.profile, fit.centre)
    truth = true_angles(cam, fr, ref.profile.radii_px)
    assert np.abs(ref.centre - fr.centre).max() < 1.0
    assert _gauge_error_deg(ref.profile.theta, truth) < 0.5
    assert 0.55 < ref.rms_px < 0.85                     # σ √2 of one noisy image per match


def test_model_rays_beyond_90_degrees():
    cam, fr, views = _scene("parabolic")
    fit = calibrate_at(_circle_pairs(views), fr.centre, RadialOptions(kind="central"))
    truth = true_angles(cam, fr, fit.profile.radii_px)
    model = profile_model(Profile.from_angles(fit.profile.radii_px, truth), fit.centre, SIZE, step=6.0)
    rng = np.random.default_rng(3)
    ang = rng.uniform(-np.pi, np.pi, 300)
    rad = rng.uniform(fit.profile.radii_px[0], 380, 300)              # the calibrated circles
    px = fr.centre + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    _, d = model.unproject(px)
    _, d_true = cam.unproject(px)
    assert np.degrees(np.arccos(d_true[:, 2])).max() > 120
    err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d, d_true), -1, 1)))
    assert np.nanmax(err) < 0.05


def test_gauge_keeps_90_degrees_and_the_focal_scale():
    th = np.radians([10.0, 45.0, 90.0, 120.0, 170.0])
    g = gauge(th, 3.0)
    assert np.allclose(np.tan(g[[0, 1, 3, 4]]), 3.0 * np.tan(th[[0, 1, 3, 4]]))
    assert abs(g[2] - np.pi / 2) < 1e-12 and np.all(np.diff(g) > 0)
    prof = Profile.from_angles([10.0, 20.0, 30.0, 200.0], np.arctan([0.05, 0.1, 0.15, -1.0]) % np.pi)
    f = prof.with_focal(100.0)
    assert np.allclose(np.tan(f.theta[:3]), [0.1, 0.2, 0.3]) and f.theta[3] > np.pi / 2
    with pytest.raises(SelfCalibrationError, match="below 90°"):
        Profile.from_angles([100.0, 200.0], np.radians([100.0, 120.0])).with_focal(100.0)
