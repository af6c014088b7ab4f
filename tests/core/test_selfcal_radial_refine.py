"""The joint refinement of the central radial self-calibration (core/selfcal/radial_refine.py)
on simulated planes: from a misplaced centre and binned circles it recovers the centre
and the profile up to its interpolation error, stays near them under noise, holds a
given centre, and refuses what it cannot refine."""
import numpy as np
import pytest

from core.selfcal import Profile, RadialOptions, SelfCalibrationError, ViewPair, calibrate_at, \
    self_calibrate_radial
from core.selfcal.radial_refine import refine_central
from core.sim.plane_views import dense_matches, plane_views, radial_camera, true_cones

SIZE = (1024, 768)
OPTS = RadialOptions(kind="central", ring_width=4.0, min_matches=12, refine=True)


def _pairs(kind, noise=0.0, seed=1, step=14.0):
    cam, fr = radial_camera(kind, SIZE, (3.0, -2.0))
    views = plane_views(cam, fr, 3, seed=seed)
    rng = np.random.default_rng(seed)
    pairs = []
    for j in (1, 2):
        p, q = dense_matches(views, j, step=step)
        q2, p2 = dense_matches(views, 0, step=step, ref=j)
        q, p2 = (x + noise * rng.standard_normal(x.shape) for x in (q, p2))
        pairs.append(ViewPair(p, q, p2, q2))
    return cam, fr, pairs


def _profile_error(cam, fr, prof) -> float:
    """Max ray-angle error (deg) of a central profile after its free scale is fitted."""
    r_true, _ = true_cones(cam, fr, prof.radii_px)
    ok = np.isfinite(r_true)
    s = (prof.r[ok] @ r_true[ok]) / (prof.r[ok] @ prof.r[ok])
    return float(np.abs(np.degrees(np.arctan(s * prof.r[ok]) - np.arctan(r_true[ok]))).max())


@pytest.mark.parametrize("kind", ["fisheye", "pinhole"])
def test_centre_and_profile_recovered_from_a_misplaced_centre(kind):
    cam, fr, pairs = _pairs(kind)
    fit = calibrate_at(pairs, fr.centre + (4.0, -3.0), OPTS)      # 5 px off, 4 px rings
    ref = refine_central(pairs, fit.profile, fit.centre)
    # 16 knots over 0–290 px: the spline's interpolation error bounds the recovery
    assert np.abs(ref.centre - fr.centre).max() < 0.05
    assert _profile_error(cam, fr, ref.profile) < 0.01
    assert _profile_error(cam, fr, ref.profile) < 0.2 * _profile_error(cam, fr, fit.profile)
    assert ref.rms_px < 0.02 and ref.inlier_fraction > 0.999


def test_noise_degrades_gracefully():
    cam, fr, pairs = _pairs("fisheye", noise=0.5, seed=3)
    fit = calibrate_at(pairs, fr.centre + (2.0, -2.0), OPTS)
    ref = refine_central(pairs, fit.profile, fit.centre)
    assert np.abs(ref.centre - fr.centre).max() < 1.0
    assert _profile_error(cam, fr, ref.profile) < 0.3
    # σ = 0.5 px per coordinate in one image of each match: RMS 2D error ≈ σ √2
    assert 0.55 < ref.rms_px < 0.85


def test_a_given_centre_is_held():
    _, fr, pairs = _pairs("fisheye", step=24.0)
    c = fr.centre + (1.5, 0.5)
    res = self_calibrate_radial(pairs, SIZE, OPTS, centre=c)
    assert np.array_equal(res.fit.centre, c) and res.fit.refinement is not None


def test_refusals():
    _, fr, pairs = _pairs("fisheye", step=24.0)
    with pytest.raises(SelfCalibrationError, match="central"):
        refine_central(pairs, Profile.noncentral([10.0, 20.0, 30.0], [0.1, 0.2, 0.3], [1.0, 1.1, 1.2]),
                       fr.centre)
    with pytest.raises(SelfCalibrationError, match="3 circles"):
        refine_central(pairs, Profile.central([10.0, 20.0], [0.1, 0.2]), fr.centre)
    far = [ViewPair(p.first[:3], p.second[:3]) for p in pairs]
    with pytest.raises(SelfCalibrationError, match="8 matches"):
        refine_central(far, Profile.central([100.0, 200.0, 300.0], [0.1, 0.2, 0.3]), fr.centre)


def test_jacobian_matches_forward_differences_of_the_residuals():
    """The chain-rule Jacobian (profile and homography columns) against forward
    differences of the whole residual vector, centre free and held, away from the
    solution (the priors' rows included)."""
    from core.selfcal.radial_refine import _jacobian, _params, _residuals
    from core.sim.plane_boards import board_corners, consecutive_pairs

    cam, fr = radial_camera("fisheye", SIZE, (3.0, -2.0))
    pairs = consecutive_pairs(board_corners(cam, fr, 5, seed=2, noise_px=0.3))
    ref = refine_central(pairs, None, fr.centre + 5.0, radius_px=700.0, max_nfev=20)
    x = _params(ref) + 1e-3 * np.random.default_rng(0).standard_normal(len(_params(ref)))
    P = len(ref.homographies)
    for fixed in (None, x[:2]):
        xx = x if fixed is None else x[2:]
        args = (ref.data, ref.knots, P, 1.0, 0.1, 3.0, fixed)
        J = _jacobian(xx, *args).toarray()
        f0 = _residuals(xx, *args)
        fd = np.empty_like(J)
        for j in range(len(xx)):
            xp = xx.copy()
            xp[j] += 1e-7 * max(1.0, abs(xx[j]))
            fd[:, j] = (_residuals(xp, *args) - f0) / (xp[j] - xx[j])
        assert np.all(np.abs(J - fd).max(axis=0) <= 1e-4 * np.abs(fd).max(axis=0) + 1e-6)
