"""Per-pixel target points (docs/algorithms.md §6): exact grouping of dense matches, and the
interpolation of sparse features by local homographies inside each grid's region."""

import numpy as np
import pytest

from core.calib import build_pixel_table
from core.calib.pixels import interpolate_grid
from core.sim.truth import sim_dense, sim_sparse, true_plane_points


def interpolation_errors(typ, order, seeds=(0, 1)):
    """Errors (grid pitches) of every interpolated point against the ray-plane truth."""
    errs = []
    for seed in seeds:
        grids, cam, R, t = sim_sparse(typ, K=3, seed=seed)
        tab = build_pixel_table(grids, mode="interpolate", order=order)
        for k in range(3):
            m = tab.interpolated[k]
            q = true_plane_points(cam, tab.pixels[m], R[k], t[k])
            errs.append(np.linalg.norm(tab.Q[k][m] - q, axis=1))
    return np.concatenate(errs)


def test_exact_mode_groups_identical_pixels():
    tr, table, cam, kind = sim_dense("rig", K=3, seed=0)
    assert not table.interpolated.any()
    ps = table.common([0, 1, 2])
    assert len(ps) > 50
    # grid k's observations are exactly the table's rows for them
    for k in range(3):
        assert np.isfinite(table.Q[k][table.seen[k]]).all()
    np.testing.assert_array_equal(table.seen[:, ps], True)


def test_auto_picks_exact_for_dense_and_interpolate_for_sparse():
    _, dense, _, _ = sim_dense("pinhole", K=3, seed=0)
    grids = [(dense.image_ids[k], dense.pixels[dense.seen[k]], dense.Q[k][dense.seen[k]])
             for k in range(3)]
    assert not build_pixel_table(grids, mode="auto").interpolated.any()
    sparse, *_ = sim_sparse("pinhole", K=3, seed=0)
    assert build_pixel_table(sparse, mode="auto").interpolated.any()


def test_homography_interpolation_is_exact_for_perspective_views():
    """An undistorted pinhole maps the grid plane by a homography: exact up to rounding."""
    rng = np.random.default_rng(0)
    H = np.array([[40.0, 3.0, 300.0], [-2.0, 38.0, 200.0], [1e-3, 2e-3, 1.0]])
    xy = np.stack(np.meshgrid(np.arange(10.0), np.arange(8.0)), -1).reshape(-1, 2)
    ph = np.column_stack([xy, np.ones(len(xy))]) @ H.T
    px = ph[:, :2] / ph[:, 2:]
    pts = np.column_stack([xy, np.zeros(len(xy))])
    inner = rng.uniform([1.5, 1.5], [7.5, 5.5], (200, 2))
    qh = np.column_stack([inner, np.ones(len(inner))]) @ H.T
    query = qh[:, :2] / qh[:, 2:]
    for order in (1, 2):
        out = interpolate_grid(px, pts, query, order=order)
        assert np.isfinite(out).all()
        np.testing.assert_allclose(out[:, :2], inner, atol=1e-9)


def test_no_extrapolation_outside_the_grid_region():
    grids, cam, R, t = sim_sparse("pinhole", K=3, seed=0)
    px, pts = grids[0][1], grids[0][2]
    far = np.array([[px[:, 0].min() - 30.0, px[:, 1].mean()], [px[:, 0].max() + 25.0, 10.0]])
    assert np.isnan(interpolate_grid(px, pts, far)).all()


def test_rig_tile_borders_are_not_bridged():
    """Features of one grid in two tiles of a rig image: no pixel between them is filled."""
    err = interpolation_errors("stereo", 2)
    assert len(err) > 1000
    assert err.max() < 1e-9                  # undistorted tiles: exact, nothing bridged


@pytest.mark.parametrize("typ,rms_max,p95_max", [("pinhole", 5e-4, 1e-3),
                                                 ("fisheye", 5e-3, 1e-2)])
def test_interpolation_error_is_small(typ, rms_max, p95_max):
    """Measured error added by interpolation, in grid pitches (report: benchmarks/
    interpolation_error.py); the quadratic correction beats the plain homography."""
    e2 = interpolation_errors(typ, 2)
    e1 = interpolation_errors(typ, 1)
    assert len(e2) > 800
    rms2, rms1 = np.sqrt(np.mean(e2 ** 2)), np.sqrt(np.mean(e1 ** 2))
    assert rms2 < rms_max and np.percentile(e2, 95) < p95_max
    assert rms2 < 0.5 * rms1


def test_interpolation_refuses_3d_targets():
    grids = [("a", np.random.rand(20, 2) * 100, np.random.rand(20, 3)),
             ("b", np.random.rand(20, 2) * 100, np.random.rand(20, 3))]
    with pytest.raises(ValueError, match="planar"):
        build_pixel_table(grids, mode="interpolate")


def test_common_and_index():
    grids, *_ = sim_sparse("pinhole", K=3, seed=1)
    tab = build_pixel_table(grids, mode="interpolate")
    ps = tab.common([0, 2])
    assert tab.seen[0, ps].all() and tab.seen[2, ps].all()
    assert tab.index(grids[1][0]) == 1
    assert tab.planar


@pytest.mark.parametrize("typ,gain", [("fisheye", 3.0), ("pinhole", 0.5)])
def test_collinear_interpolation_of_a_central_camera(typ, gain):
    """docs/algorithms.md §6 / E12: re-deriving the interpolated points from the calibrated
    centre and a direction field fitted over the features of all grids (global collinearity), with
    recalibration, cuts the fisheye's interpolation error ≥ 3× (the local homography
    assumes a locally perspective view); on a pinhole, already near-exact, it stays within
    2× of the plain error and far below a hundredth of a pitch."""
    from core.calib.linear_central import central_planar
    from core.calib.pixels import collinear_table

    def err(tab):
        e = []
        for k in range(3):
            m = tab.interpolated[k] & np.isfinite(tab.Q[k]).all(1)
            e.append(np.linalg.norm(tab.Q[k][m] - true_plane_points(cam, tab.pixels[m],
                                                                     R[k], t[k]), axis=1))
        return float(np.sqrt(np.mean(np.concatenate(e) ** 2)))

    grids, cam, R, t = sim_sparse(typ, K=3, seed=2)
    tab = plain = build_pixel_table(grids, mode="interpolate")
    for _ in range(3):
        res = central_planar(list(tab.Q))
        tab = collinear_table(tab, grids, res.center, res.R, res.t)
    assert np.array_equal(np.isfinite(tab.Q).all(-1), np.isfinite(plain.Q).all(-1))
    assert err(tab) < err(plain) / gain
    assert err(tab) < 0.01
