"""The central factorisation on short arcs of the distortion circles (a board seen in one
sector of the image), the bounded refined profile and the centre search's moves."""
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from core.selfcal import RadialOptions, ViewPair, calibrate_at, self_calibrate_radial
from core.selfcal.radial_factor import central_factor
from core.selfcal.radial_profile import gauge
from core.selfcal.radial_refine import _angles
from core.sim.plane_views import circle_matches, dense_matches, plane_views, radial_camera, true_angles

SIZE = (1024, 768)
RADII = np.arange(21.0, 280.0, 9.0)


def _sector(ref, other, centre, half_deg):
    """Matches whose reference pixel lies within ±half_deg of azimuth 30° about centre."""
    d = ref - centre
    keep = np.abs(np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - np.radians(30.0))))) < np.radians(half_deg)
    return ref[keep], other[keep]


def _arc_scene(half_deg=30.0, noise=0.0, seed=0, per_circle=240):
    cam, fr = radial_camera("fisheye", SIZE, (3.0, -2.0))
    views = plane_views(cam, fr, 3, seed=1)
    rng = np.random.default_rng(seed)
    pairs = []
    for j in (1, 2):
        p, q = _sector(*circle_matches(views, j, RADII, per_circle, seed=j), fr.centre, half_deg)
        p2, q2 = _sector(*circle_matches(views, 0, RADII, per_circle, seed=10 + j, ref=j), fr.centre, half_deg)
        pairs.append(ViewPair(p, q + rng.normal(0, noise, q.shape), q2 + rng.normal(0, noise, q2.shape), p2))
    return cam, fr, pairs


def _angle_rms_deg(theta, truth):
    """RMS ray-angle error (deg) after the best central gauge tan θ ↦ s tan θ."""
    res = minimize_scalar(lambda ls: np.mean((gauge(theta, np.exp(ls)) - truth) ** 2), bounds=(-6, 6),
                          method="bounded", options={"xatol": 1e-12})
    return float(np.degrees(np.sqrt(res.fun)))


def test_short_arcs_exact_without_noise():
    cam, fr, pairs = _arc_scene(30.0)
    fit = calibrate_at(pairs, fr.centre, RadialOptions(kind="central", ring_width=1.0))
    assert len(fit.profile.radii_px) >= 20
    assert _angle_rms_deg(fit.profile.theta, true_angles(cam, fr, fit.profile.radii_px)) < 1e-6
    assert fit.score < 1e-6


def test_short_arcs_with_noise_beat_the_per_circle_factorisation():
    """On 60° arcs with 0.2 px noise, each circle's own Σ is poorly conditioned: the rank-1
    fit of K built from them (the start) is far off; the fit on the matches is not."""
    errs, per_circle = [], []
    for seed in range(3):
        cam, fr, pairs = _arc_scene(30.0, noise=0.2, seed=seed)
        fit = calibrate_at(pairs, fr.centre, RadialOptions(kind="central", ring_width=1.0))
        truth = true_angles(cam, fr, fit.profile.radii_px)
        errs.append(_angle_rms_deg(fit.profile.theta, truth))
        common = sorted(set.intersection(*(set(d.rings) for d in fit.directions)))
        cf = central_factor([np.array([d.fits[r].sigma for r in common]) for d in fit.directions])
        per_circle.append(_angle_rms_deg(cf.theta, truth))
    assert np.median(errs) < 1.5                 # measured 0.68° (per-circle: 18°)
    assert np.median(errs) < 0.1 * np.median(per_circle)


@pytest.mark.slow
def test_search_moves_its_grid_to_a_centre_beyond_its_reach():
    """Steps (2, 1) px with half-width 2 reach 6 px from the start; the centre is 12 px
    away, so the grid must move onto the border's best candidate (and stop there).
    Dense matches on a pixel grid: 2 px rings hold matches about any candidate."""
    cam, fr = radial_camera("fisheye", SIZE, (3.0, -2.0))
    views = plane_views(cam, fr, 2, seed=1)
    p, q = dense_matches(views, 1, step=7.0)
    p2, q2 = dense_matches(views, 0, step=7.0, ref=1)
    res = self_calibrate_radial([ViewPair(p, q, q2, p2)], SIZE, RadialOptions(kind="central", centre_score="azimuth", refine=False),
                                start=fr.centre + (9.0, -8.0), steps=(2.0, 1.0))
    assert res.search.converged and not res.warnings
    assert np.abs(res.fit.centre - fr.centre).max() <= 1.0


@pytest.mark.parametrize("delta", [np.full(8, 3.0), np.linspace(-2, 4, 8), np.full(8, -6.0)])
def test_refined_profile_stays_within_0_and_180_degrees_and_increases(delta):
    knots = np.linspace(40.0, 320.0, 8)
    f = _angles(knots, delta)
    r = np.linspace(0.0, 320.0, 2001)
    th = f(r)
    assert th[0] == 0.0 and np.all(th < np.pi) and np.all(np.diff(th) > 0)
    assert np.all(f(r, 1) > 0)
