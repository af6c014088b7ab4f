"""Ray fitting from posed grid points (docs/algorithms.md §3.4, §4.5, §5.4) and the PixelTable
version."""
import numpy as np

from core.calib import fit_ray_axial, fit_ray_noncentral, fit_rays, fit_rays_central
from core.calib.pixels import PixelTable
from core.calib.rays import closest_point_to_lines


def test_noncentral_line_through_points():
    o_true, d_true = np.array([1.0, 2.0, 0.5]), np.array([0.2, -0.1, 1.0]) / np.linalg.norm(
        [0.2, -0.1, 1.0])
    X = o_true + np.array([[2.0], [5.0], [9.0]]) * d_true
    o, d = fit_ray_noncentral(X, ref=np.zeros(3))
    np.testing.assert_allclose(d, d_true, atol=1e-12)            # oriented away from ref
    w = o_true - o
    assert np.linalg.norm(w - (w @ d) * d) < 1e-12
    assert abs(o @ d) < 1e-12                                      # foot of the perpendicular


def test_central_direction_and_orientation():
    O = np.array([0.1, -0.2, 0.3])
    d_true = np.array([0.3, 0.4, -0.866])
    d_true /= np.linalg.norm(d_true)
    D = fit_rays_central(O, [O + np.array([[1.0], [4.0]]) * d_true, (O + 2.5 * d_true)[None]])
    np.testing.assert_allclose(D, [d_true, d_true], atol=1e-12)


def test_axial_ray_meets_the_axis():
    A, D = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
    o_true = np.array([0.7, 0.0, 0.0])
    d_true = np.array([0.1, 0.6, 0.8]) / np.linalg.norm([0.1, 0.6, 0.8])
    X = o_true + np.array([[3.0], [5.0], [8.0]]) * d_true
    o, d = fit_ray_axial(X, A, D)
    np.testing.assert_allclose(o, o_true, atol=1e-12)
    np.testing.assert_allclose(d, d_true, atol=1e-12)


def test_fit_rays_table_needs_enough_points():
    """Central rays need 1 point, axial / non-central rays 2; NaN rows otherwise."""
    Q = np.full((3, 3, 3), np.nan)
    Q[0, 0] = [0.0, 0.0, 0.0]                       # pixel 0: one point
    Q[0, 1], Q[1, 1] = [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]   # pixel 1: two points
    R = np.array([np.eye(3), np.eye(3), np.eye(3)])
    t = np.array([[0.0, 0, 0], [0, 0, 2.0], [0, 0, 4.0]])
    tab = PixelTable(np.zeros((3, 2)), Q, np.zeros((3, 3), bool), np.array(["a", "b", "c"]))
    o, d, n = fit_rays(tab, R, t, "central", center=np.array([0.0, 0.0, 10.0]))
    np.testing.assert_array_equal(n, [1, 2, 0])
    assert np.isfinite(d[:2]).all() and np.isnan(d[2]).all()
    o, d, n = fit_rays(tab, R, t, "noncentral")
    assert np.isnan(d[0]).all() and np.isfinite(d[1]).all() and np.isnan(d[2]).all()
    # grid 1 not posed yet (NaN pose): pixel 1 keeps only one point
    t2 = t.copy()
    t2[1] = np.nan
    o, d, n = fit_rays(tab, R, t2, "noncentral")
    assert n[1] == 1 and np.isnan(d[1]).all()


def test_closest_point_to_lines():
    P = np.array([1.0, -2.0, 3.0])
    d = np.random.default_rng(0).normal(size=(10, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = P + 3 * d
    np.testing.assert_allclose(closest_point_to_lines(o, d), P, atol=1e-12)
    assert np.isnan(closest_point_to_lines(o[:1], d[:1])).all()
