"""Radially symmetric self-calibration (docs/algorithms.md §9) on simulated planes: exact."""
import numpy as np
import pytest

from core.selfcal import (CircleOptions, Profile, RadialOptions, SelfCalibrationError, ViewPair,
                          calibrate_at, profile_model, self_calibrate_radial, undistortion_maps)
from core.sim.plane_views import circle_scene as scene
from core.sim.plane_views import true_cones

SIZE = (1024, 768)


def _scale_fit(est, truth):
    s = (est @ truth) / (est @ est)
    return s * est


@pytest.mark.parametrize("kind", ["fisheye", "pinhole"])
def test_central_profile_exact_up_to_one_scale(kind):
    cam, fr, _, pairs = scene(kind)
    fit = calibrate_at(list(pairs), fr.centre, RadialOptions(kind="central"))
    r_true, d_true = true_cones(cam, fr, fit.profile.radii_px)
    assert np.allclose(d_true, 1.0)
    assert np.abs(_scale_fit(fit.profile.r, r_true) - r_true).max() < 1e-9 * r_true.max()
    s = fit.singular_values
    assert s[1] / s[0] < 1e-10                                      # K has rank 1
    assert fit.rms_px < 1e-8 and not fit.warnings


def test_noncentral_sphere_slopes_exact_vertices_up_to_scale_and_shift():
    cam, fr, _, pairs = scene("sphere")
    fit = calibrate_at(list(pairs), fr.centre, RadialOptions(kind="noncentral"))
    r_true, d_true = true_cones(cam, fr, fit.profile.radii_px)
    s = fit.singular_values
    assert s[1] / s[0] > 1e-5 and s[2] / s[1] < 1e-6                # K has rank 2
    slope_true = r_true / d_true
    sign = np.sign(fit.profile.slope @ slope_true)
    assert np.abs(sign * fit.profile.slope - slope_true).max() < 1e-6 * np.abs(slope_true).max()
    dn = fit.profile.d - fit.profile.d[0]
    dt = d_true - d_true[0]
    assert np.abs(dn / dn[-1] - dt / dt[-1]).max() < 1e-6


def test_central_model_on_noncentral_data_warns_about_rank():
    _, fr, _, pairs = scene("sphere")
    fit = calibrate_at(list(pairs), fr.centre, RadialOptions(kind="central"))
    assert any("rank 2" in w for w in fit.warnings)


def test_centre_search_finds_the_distortion_centre_exactly():
    _, fr, _, pairs = scene("fisheye", offset=(3.0, -2.0), step=24.0, per_circle=12)
    res = self_calibrate_radial(list(pairs), SIZE, RadialOptions(kind="central", centre_score="azimuth", refine=False),
                                steps=(2.0, 1.0))
    assert np.abs(res.fit.centre - fr.centre).max() < 1e-9
    assert res.search.converged and res.fit.rms_px < 1e-8
    at_truth = res.search.scores[np.argmin(np.abs(res.search.centres - fr.centre).sum(axis=1))]
    assert at_truth == res.search.scores[res.search.level == 1].min()


def test_several_view_pairs_by_concatenation():
    cam, fr, _, pairs = scene("fisheye", n_views=3, step=24.0)
    fit = calibrate_at(list(pairs), fr.centre, RadialOptions(kind="central"))
    assert fit.K.shape[1] == 16                                       # [K K' …]: 2 pairs × 2 directions
    r_true, _ = true_cones(cam, fr, fit.profile.radii_px)
    assert np.abs(_scale_fit(fit.profile.r, r_true) - r_true).max() < 1e-9 * r_true.max()


def test_known_aspect_ratio():
    cam, fr, _, pairs = scene("fisheye", step=24.0)
    gamma = 1.1
    c = fr.centre

    def stretch(p):
        return c + (p - c) * (1.0, gamma)

    stretched = [ViewPair(stretch(p.first), stretch(p.second), stretch(p.back_first), stretch(p.back_second))
                 for p in pairs]
    fit = calibrate_at(stretched, c, RadialOptions(kind="central", aspect=gamma))
    r_true, _ = true_cones(cam, fr, fit.profile.radii_px)
    assert np.abs(_scale_fit(fit.profile.r, r_true) - r_true).max() < 1e-9 * r_true.max()
    try:                                                              # γ = 1 assumed: the rings
        wrong = calibrate_at(stretched, c, RadialOptions(kind="central", ring_width=12.0))
        assert wrong.rms_px > 1e3 * max(fit.rms_px, 1e-9)              # are not circles
    except SelfCalibrationError as e:
        assert "distortion circles" in str(e)


def test_ransac_per_circle_rejects_outliers():
    """10 % of the matches moved 5-30 px across the radius (eq. 10.2 sees azimuths only:
    a purely radial displacement is invisible to it by construction)."""
    cam, fr, _, pairs = scene("fisheye", step=24.0, per_circle=30)
    rng = np.random.default_rng(0)
    bad = []
    for p in pairs:
        q = p.second.copy()
        idx = rng.choice(len(q), len(q) // 10, replace=False)
        radial = (q[idx] - fr.centre) / np.linalg.norm(q[idx] - fr.centre, axis=1, keepdims=True)
        across = np.column_stack([-radial[:, 1], radial[:, 0]])
        q[idx] += across * (rng.uniform(5, 30, len(idx)) * rng.choice([-1, 1], len(idx)))[:, None]
        bad.append(ViewPair(p.first, q, p.back_first, p.back_second))
    fit = calibrate_at(bad, fr.centre, RadialOptions(kind="central", circles=CircleOptions(iterations=200)))
    r_true, _ = true_cones(cam, fr, fit.profile.radii_px)
    assert np.abs(_scale_fit(fit.profile.r, r_true) - r_true).max() < 1e-8 * r_true.max()


def test_generic_model_rays_match_the_camera():
    cam, fr, _, pairs = scene("fisheye")
    fit = calibrate_at(list(pairs), fr.centre, RadialOptions(kind="central"))
    r_true, _ = true_cones(cam, fr, fit.profile.radii_px)
    prof = Profile.central(fit.profile.radii_px, _scale_fit(fit.profile.r, r_true))
    model = profile_model(prof, fit.centre, SIZE, step=6.0)
    assert model.kind == "central"
    rng = np.random.default_rng(3)
    ang = rng.uniform(-np.pi, np.pi, 200)
    rad = rng.uniform(30, 270, 200)
    px = fr.centre + np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    _, d = model.unproject(px)
    _, d_true = cam.unproject(px)
    d_true = d_true * (1, 1, 1)                                        # camera frame: x right, y down, z forward
    err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d, d_true), -1, 1)))
    assert np.nanmax(err) < 0.02


def test_undistortion_maps_send_pinhole_pixels_to_their_rays():
    cam, fr, _, pairs = scene("fisheye")
    fit = calibrate_at(list(pairs), fr.centre, RadialOptions(kind="central"))
    r_true, _ = true_cones(cam, fr, fit.profile.radii_px)
    prof = Profile.central(fit.profile.radii_px, _scale_fit(fit.profile.r, r_true))
    f = 200.0
    mu, mv = undistortion_maps(prof, fit.centre, SIZE, focal_px=f, out_size=(200, 150))
    v, u = np.mgrid[0:150:7, 0:200:7]
    src = np.column_stack([mu[v, u].ravel(), mv[v, u].ravel()])
    want = np.column_stack([(u.ravel() - 99.5) / f, (v.ravel() - 74.5) / f, np.ones(u.size)])
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    _, got = cam.unproject(src.astype(float))
    err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", got, want), -1, 1)))
    assert np.nanmax(err) < 0.01                                     # float32 maps


def test_too_few_matches_per_circle_is_refused():
    _, fr, _, pairs = scene("fisheye", per_circle=6)
    with pytest.raises(SelfCalibrationError, match="at least 8 matches"):
        calibrate_at(list(pairs), fr.centre, RadialOptions(kind="central"))
    with pytest.raises(SelfCalibrationError, match="at least 5 matches"):
        RadialOptions(min_matches=4)


def test_axial_pure_translation_towards_a_fronto_parallel_plane_is_refused():
    _, fr, _, pairs = scene("fisheye", motion="axial-translation", step=24.0)
    with pytest.raises(SelfCalibrationError, match="translation along the optical axis"):
        calibrate_at(list(pairs), fr.centre, RadialOptions(kind="central"))


def test_lateral_pure_translation_parallel_to_a_fronto_parallel_plane():
    """Central: the profile is still recovered (K = r (1 - C) (0, 1, 1, 0) has rank 1);
    non-central: refused, the cones cannot be separated."""
    cam, fr, _, pairs = scene("fisheye", motion="lateral-translation", step=24.0)
    fit = calibrate_at(list(pairs), fr.centre, RadialOptions(kind="central"))
    r_true, _ = true_cones(cam, fr, fit.profile.radii_px)
    assert np.abs(_scale_fit(fit.profile.r, r_true) - r_true).max() < 1e-9 * r_true.max()
    cam, fr, _, pairs = scene("sphere", motion="lateral-translation", step=24.0)
    with pytest.raises(SelfCalibrationError, match="rank 1"):
        calibrate_at(list(pairs), fr.centre, RadialOptions(kind="noncentral"))


def test_bad_input_is_refused():
    with pytest.raises(SelfCalibrationError, match="at least one view pair"):
        calibrate_at([], (0, 0))
    with pytest.raises(SelfCalibrationError, match="two \\(N, 2\\) arrays"):
        ViewPair(np.zeros((3, 2)), np.zeros((4, 2)))
    with pytest.raises(SelfCalibrationError, match="kind"):
        RadialOptions(kind="axial")
