"""Plane homographies, para self-calibration, calibration transfer and radial distortion
from a para · division pair (docs/epipolar.md §4, §5): exact on noise-free data, refusals with
reasons."""
import dataclasses

import numpy as np
import pytest

from core import epipolar as ep
from core.epipolar.experiments import b2_cameras, s2_trial, s3_trial
from core.epipolar.synthetic import demo_cameras, rotation, sample_scene

CAMS = demo_cameras()
PARA, PERSP = CAMS["para"], CAMS["persp"]
TRUE = ep.ParaIntrinsics(PARA.r, PARA.x0, PARA.y0)


def assert_intrinsics(got, want=TRUE, tol=1e-6):
    assert abs(got.r - want.r) < tol * want.r
    assert abs(got.x0 - want.x0) < tol * want.x0 and abs(got.y0 - want.y0) < tol * want.y0


def plane_points(n, seed):
    rng = np.random.default_rng(seed)
    nrm = np.array([0.15, -0.1, -1.0]) / np.linalg.norm([0.15, -0.1, -1.0])
    d = 4.0
    o, dr = PERSP.rays(rng.uniform([50, 50], [590, 430], (n, 2)))
    X = o + (-(o @ nrm + d) / (dr @ nrm))[:, None] * dr
    return X, nrm, d


def test_plane_homography_maps_para_points_and_has_n_c_as_null_vector():
    X, nrm, d = plane_points(30, 0)
    H = ep.plane_homography(PARA, PERSP, nrm, d)
    assert H.shape == (3, 4) and np.linalg.matrix_rank(H) == 3
    assert np.abs(ep.transfer_points(H, PARA.project(X), "sturm4") - PERSP.project(X)).max() < 1e-8
    v = np.linalg.svd(H)[2][-1]
    assert ep.same_up_to_scale(v[:, None], PARA.null_vector()[:, None]) < 1e-10
    # F ~ [e_p]x H for any plane (docs/epipolar.md §4.1)
    e = PERSP.K @ PERSP.R @ (PARA.center - PERSP.center)
    F = ep.fundamental_from_cameras(PERSP, PARA).F
    assert ep.same_up_to_scale(ep.lifting.skew(e) @ H, F) < 1e-10


@pytest.mark.parametrize("n", [6, 7, 20])
def test_homography_self_calibration_is_exact_without_noise(n):
    X, _, _ = plane_points(n, 1)
    H = ep.estimate_homography(PARA.project(X), PERSP.project(X), "sturm4")
    assert_intrinsics(ep.para_from_homography(H))
    assert_intrinsics(ep.calibrate_para(homography=H))


def test_homography_needs_six_points():
    X, _, _ = plane_points(5, 1)
    with pytest.raises(ep.TooFewCorrespondences, match="at least 6"):
        ep.estimate_homography(PARA.project(X), PERSP.project(X), "sturm4")


def test_s2_experiment_exact_at_zero_noise():
    r = s2_trial(0.0, np.random.default_rng(0))
    assert not r["failed"] and max(r["x0_px"], r["y0_px"], r["r_px"]) < 1e-5


def other_persp(dc, rot):
    return dataclasses.replace(PERSP, center=PERSP.center + np.asarray(dc),
                               R=rotation(*rot) @ PERSP.R)


def test_self_calibration_from_two_fundamental_matrices_is_exact():
    F1 = ep.fundamental_from_cameras(PERSP, PARA).F                       # para right
    F2 = ep.fundamental_from_cameras(PARA, other_persp([-2.5, 1.0, 0.2], (0, 0.3, 0))).F  # left
    assert_intrinsics(ep.para_from_fundamentals([(F1, "right"), (F2, "left")]), tol=1e-8)
    assert_intrinsics(ep.calibrate_para(fundamentals=[(F1, "right"), (F2, "left")]), tol=1e-8)
    # noise-free estimates of both F's work as well
    cams2 = other_persp([-2.5, 1.0, 0.2], (0, 0.3, 0))
    _, (a, b) = sample_scene([PERSP, PARA], 40, np.random.default_rng(0))
    _, (c, d) = sample_scene([cams2, PARA], 40, np.random.default_rng(1))
    G1 = ep.estimate_fundamental(a, b, "persp", "para").F
    G2 = ep.estimate_fundamental(c, d, "persp", "para").F
    assert_intrinsics(ep.para_from_fundamentals([(G1, "right"), (G2, "right")]), tol=1e-6)


def test_one_fundamental_matrix_is_refused_with_the_reason():
    F = ep.fundamental_from_cameras(PERSP, PARA).F
    with pytest.raises(ep.Underdetermined, match="one fundamental matrix leaves"):
        ep.calibrate_para(fundamentals=[(F, "right")])
    with pytest.raises(ep.Underdetermined):
        ep.para_from_fundamentals([(F, "right")])
    # the ambiguity is real: another point of F's null line is a valid para camera too,
    # and F is exactly "essential" for it (docs/epipolar.md §4.3)
    N = np.linalg.svd(F)[2][-2:].T
    n = PARA.null_vector() / np.linalg.norm(PARA.null_vector())
    w = N.T @ n
    m = N @ np.array([w[1], -w[0]])
    other = ep.intrinsics_from_null_vector(n - 1e-4 * m / np.linalg.norm(m))
    assert abs(other.r - TRUE.r) > 10.0
    E = ep.essential_from_fundamental(F, PERSP.K, other)
    s = np.linalg.svd(E, compute_uv=False)
    assert abs(s[0] - s[1]) < 1e-6 * s[0] and s[2] < 1e-10


def test_parallel_baselines_refused():
    F1 = ep.fundamental_from_cameras(PERSP, PARA).F
    p2 = dataclasses.replace(PERSP, center=PARA.center + 2 * (PERSP.center - PARA.center))
    F2 = ep.fundamental_from_cameras(p2, PARA).F
    with pytest.raises(ep.Underdetermined, match="parallel"):
        ep.para_from_fundamentals([(F1, "right"), (F2, "right")])


def test_known_centre_and_same_camera_routes_are_exact():
    F = ep.fundamental_from_cameras(PERSP, PARA).F
    assert_intrinsics(ep.calibrate_para(fundamentals=[(F, "right")], centre=(512.0, 384.0)))
    para2 = dataclasses.replace(PARA, center=np.array([0.6, 0.4, -0.3]), R=rotation(0.3, 0.1, -0.2))
    Fcc = ep.fundamental_from_cameras(PARA, para2).F
    assert_intrinsics(ep.calibrate_para(same_camera_F=Fcc), tol=1e-8)


def test_calibration_transfer_focal_is_exact_and_refuses_inconsistent_input():
    F = ep.fundamental_from_cameras(PERSP, PARA).F
    Kk = np.array([[1.0, 0, 320], [0, 1.0, 240], [0, 0, 1]])
    assert abs(ep.focal_from_para(F, TRUE, Kk) - 800.0) < 1e-8
    assert abs(ep.focal_from_para(F.T, TRUE, Kk, para_side="left") - 800.0) < 1e-8
    assert s3_trial(0.0, np.random.default_rng(0))["f_pct"] < 1e-8
    # a matrix that is no persp · para F of this para camera (seed 0: negative radicand)
    bogus = ep.estimate.enforce_rank(np.random.default_rng(0).normal(size=(3, 4)), 2)
    with pytest.raises(ep.NoValidCamera, match="radicand"):
        ep.focal_from_para(bogus, TRUE)


def test_invalid_null_vector_refused():
    with pytest.raises(ep.NoValidCamera, match="r²"):
        ep.intrinsics_from_null_vector([1.0, 2.0, 0.0, 1.0])


def test_para_division_two_step_recovers_distortion_exactly():
    para, div = b2_cameras()
    _, (pa, pd) = sample_scene([para, div], 60, np.random.default_rng(0), ref=1)
    res = ep.para_division_two_step(pa, pd, (div.cx, div.cy))
    assert abs(res.xi_d - div.xi_d) < 1e-8 * abs(div.xi_d)
    # the undistorted epipole is the pinhole image of the para centre
    x = div.K @ div.R @ (para.center - div.center)
    assert np.allclose(res.epipole, x[:2] / x[2] + [div.cx, div.cy], atol=1e-5)
    assert np.max(ep.epipolar_residuals(res.fundamental, pa, pd)[2]) < 1e-8
    assert abs(res.corner_displacement((1280, 853)) - 145.70) < 0.01
    # undistortion maps to the pinhole image
    X, (_, q) = sample_scene([para, div], 5, np.random.default_rng(1), ref=1)
    y = (X - div.center) @ div.R.T @ div.K.T
    assert np.allclose(res.undistort(q), y[:, :2] / y[:, 2:] + [div.cx, div.cy], atol=1e-6)
