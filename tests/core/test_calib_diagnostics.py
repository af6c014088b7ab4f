"""docs/algorithms.md §10.4 trust warnings 3, 4 and 11 (core.calib.diagnostics) and their use
by the chain."""
from __future__ import annotations

import numpy as np
import pytest

from core.calib import diagnostics as dg
from core.calib.chain import calibrate_generic
from core.sim.poses import rotation_about
from core.sim.scenes import dense_scene


def _grid_points(n=11, side=10.0):
    u = np.linspace(-side / 2, side / 2, n)
    x, y = np.meshgrid(u, u)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def test_rotation_about_an_in_plane_line_is_flagged_with_its_pixels():
    Q = _grid_points()
    R0, t0 = rotation_about((1, 0, 0), np.radians(20)), np.array([0.0, 0.0, 30.0])
    # grid 1 = grid 0 turned 35° about the target line x = 2 (direction y, in the plane)
    p, a = np.array([2.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    G = rotation_about(a, np.radians(35))
    R1, t1 = R0 @ G, R0 @ (p - G @ p) + t0
    # grid 2: a generic pose
    R2, t2 = rotation_about((1, 1, 0), np.radians(25)), np.array([1.0, -2.0, 28.0])
    R, t = np.array([R0, R1, R2]), np.array([t0, t1, t2])
    # per-pixel target points: each grid shows its own points at the pixels of grid 0
    Qs = np.stack([Q, Q, Q])                 # the flagged pixels are those on x = 2 in a grid
    pairs, flagged = dg.fixed_line_pairs(R, t, Qs, ["a", "b", "c"])
    assert pairs == [("a", "b")]
    np.testing.assert_array_equal(flagged, np.isclose(Q[:, 0], 2.0))
    # a screw motion (translation along the axis) keeps no line fixed
    R1s, t1s = R1, t1 + R0 @ a * 1.0
    pairs, _ = dg.fixed_line_pairs(np.array([R0, R1s]), np.array([t0, t1s]), Qs[:2], ["a", "b"])
    assert pairs == []


def test_short_spread_rays_flagged():
    o = np.zeros((3, 3))
    d = np.tile([0.0, 0.0, 1.0], (3, 1))
    X = np.full((3, 3, 3), np.nan)
    X[0, :2] = [[0, 0, 10.0], [0, 0, 10.2]]          # 2 % spread: flagged
    X[1, :2] = [[0, 0, 10.0], [0, 0, 15.0]]          # 40 %: fine
    X[2, 0] = [0, 0, 10.0]                           # one point: no spread to judge
    np.testing.assert_array_equal(dg.short_spread_rays(X, o, d), [True, False, False])
    assert dg.spread_warning(np.array([True, False, False]), 3, "axial").startswith("1 of 3")
    assert dg.spread_warning(np.array([True, False, False]), 3, "central") is None


def test_minimal_noncentral_rays_flagged():
    n = np.array([2, 2, 3, 4, 0, 1])
    m, w = dg.minimal_rays(n, "noncentral")
    np.testing.assert_array_equal(m, [True, True, False, False, False, False])
    assert w.startswith("2 of 4 non-central rays rest on only two grid points")
    assert dg.minimal_rays(n, "axial")[1] is None


@pytest.mark.slow
def test_chain_warns_of_minimal_rays_and_keeps_the_pixels():
    """Four grids of a rig: the pixels seen by two grids have exactly determined rays."""
    ms, _ = dense_scene("rig", K=4, seed=0, min_views=2)
    cal = calibrate_generic(ms, "noncentral", robust=False)
    w = [x for x in cal.warnings if "rest on only two grid points" in x]
    assert len(w) == 1
    px = cal.info["minimal_ray_pixels"]
    assert len(px) == int(w[0].split(" of ")[0])
    # a well-spread central scene raises none of the three
    ms, _ = dense_scene("pinhole", K=6, seed=1, min_views=2)
    cal = calibrate_generic(ms, "central", robust=False)
    assert not any(k in cal.info for k in ("fixed_line_pixels", "short_spread_pixels",
                                           "minimal_ray_pixels"))
