"""The misprints of the thesis corrected in docs/algorithms.md §9.2 and §9.4: each test shows the
corrected form holds exactly on simulated data and the printed form does not."""
import numpy as np
from scipy.optimize import brentq

from core.selfcal.radial_geometry import (azimuth_minor, camera1_point, coupled_variables, plane_point,
                                          radial_minor)
from core.sim.plane_views import plane_views, radial_camera, true_cones

CAM, FR = radial_camera("fisheye", (1024, 768), (3.0, -2.0))
VIEWS = plane_views(CAM, FR, 2, seed=1)
R, T, PLANE = VIEWS.relative(1)
A, B = coupled_variables(R, T, PLANE)
RADII = np.array([40.0, 90.0, 150.0])
R2, D2 = true_cones(CAM, FR, RADII)


def _alpha(beta, r2=R2[0], d2=D2[0], a=A, b=B):
    X = camera1_point(r2, d2, beta, a, b, PLANE)
    return np.arctan2(X[..., 1], X[..., 0])


def test_intersection_point_second_entry_has_the_factor_one_minus_C_d2():
    beta = np.linspace(-3, 3, 7)
    P = plane_point(R2[1], D2[1], beta, PLANE)
    X = P[:, :3] / P[:, 3:4]
    assert np.abs(X @ PLANE - 1).max() < 1e-12                      # on the plane
    printed = P.copy()
    printed[:, 1] = R2[1] * np.sin(beta)                             # without (1 - C d2)
    Xp = printed[:, :3] / printed[:, 3:4]
    assert np.abs(Xp @ PLANE - 1).max() > 1e-3


def test_a31_reads_plus_A_t3_not_plus_C_t3():
    """a3· enters only the second minor (eq. 10.4); with a31 = R31 + C t3 (printed) it fails."""
    beta = np.linspace(-3, 3, 11)
    alpha = _alpha(beta, R2[1], D2[1])
    X = camera1_point(R2[1], D2[1], beta, A, B, PLANE)
    rho, z = np.hypot(X[:, 0], X[:, 1]) / X[:, 3], X[:, 2] / X[:, 3]
    r1, d1 = rho / (1 - z), np.ones_like(beta)                       # the central cone d1 = 1 through it
    good = radial_minor(alpha, beta, r1, d1, R2[1], D2[1], A, B, PLANE)
    assert np.abs(good).max() < 1e-12
    a_printed = A.copy()
    a_printed[2, 0] = R[2, 0] + PLANE[2] * T[2]
    a_printed[2, 1] = R[2, 1] + PLANE[2] * T[2]
    bad = radial_minor(alpha, beta, r1, d1, R2[1], D2[1], a_printed, B, PLANE)
    assert np.abs(bad).max() > 1e-4


def test_eq_10_2_holds_and_does_not_depend_on_camera_1():
    beta = np.linspace(-3, 3, 13)
    alpha = _alpha(beta, R2[2], D2[2])
    assert np.abs(azimuth_minor(alpha, beta, R2[2], D2[2], A, B)).max() < 1e-12


def _beta_at_alpha(alpha0, r2, d2):
    """β on circle (r2, d2) whose plane point is seen at azimuth alpha0 (or alpha0 + π)."""
    def f(b):
        X = camera1_point(r2, d2, b, A, B, PLANE)
        return np.cos(alpha0) * X[1] - np.sin(alpha0) * X[0]
    grid = np.linspace(-np.pi, np.pi, 721)
    vals = np.array([f(b) for b in grid])
    k = int(np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0])
    return brentq(f, grid[k], grid[k + 1], xtol=1e-15)


def test_table_10_1_signs_before_sin_alpha_are_minus():
    r2 = R2[1]                                                       # central: d2 = 1
    s21, s22, s11, s12 = A[1, 0] + B[1, 0], A[1, 1] + B[1, 1], A[0, 0] + B[0, 0], A[0, 1] + B[0, 1]
    b23, b13 = B[1, 2], B[0, 2]
    for beta, (c2, c1) in ((0.0, (s21, s11)), (np.pi / 2, (s22, s12))):
        alpha = _alpha(beta, r2, 1.0)
        ca, sa = np.cos(alpha), np.sin(alpha)
        corrected = ca * (r2 * c2 + b23) - sa * (r2 * c1 + b13)
        printed = ca * (r2 * c2 + b23) + sa * (r2 * c1 + b13)
        assert abs(corrected) < 1e-12
        assert abs(printed) > 1e-3
    # r2 = 0: the centre pixel's ray (the axis) is seen at azimuth α of b23 cα - b13 sα = 0
    X = camera1_point(0.0, 1.0, 0.0, A, B, PLANE)
    alpha = np.arctan2(X[1], X[0])
    assert abs(b23 * np.cos(alpha) - b13 * np.sin(alpha)) < 1e-12
    assert abs(b23 * np.cos(alpha) + b13 * np.sin(alpha)) > 1e-3


def test_radial_line_row_keeps_the_sin_beta_term():
    """α = π/2: (a11 + b11) r2 cβ + (a12 + b12) r2 sβ + b13 = 0 (the printed row drops sβ)."""
    r2 = R2[2]
    beta = _beta_at_alpha(np.pi / 2, r2, 1.0)
    s11, s12, b13 = A[0, 0] + B[0, 0], A[0, 1] + B[0, 1], B[0, 2]
    assert abs(s11 * r2 * np.cos(beta) + s12 * r2 * np.sin(beta) + b13) < 1e-12
    assert abs(s11 * r2 * np.cos(beta) + s12 * r2 + b13) > 1e-3
