"""The edge of a generic model's field of view in view maps: nodes beyond it are
extrapolated and the valid area is decided by the calibrated area's raster, within the
map's interpolation tolerance of the exact map (every pixel projected)."""
from __future__ import annotations

import numpy as np
import pytest

from core.models import GenericModel
from core.sim.cameras import make_camera
from core.synth import PinholeView, perspective_map
from core.synth.maps import DEFAULT_TOL, EXTEND_LAYERS, _extend


@pytest.fixture(scope="module")
def generic():
    """A generic model of a 200° fisheye on a 6 px grid, its area cut by a notch and a
    hole (an irregular border inside the image)."""
    fe = make_camera("fisheye", image_size=(480, 360))
    uu, vv = np.meshgrid(np.arange(0, 480, 6.0), np.arange(0, 360, 6.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    keep = ~((px[:, 0] > 330) & (px[:, 1] < 120))                        # a notch
    keep &= np.hypot(px[:, 0] - 150, px[:, 1] - 220) > 40                 # a hole
    o, d = fe.unproject(px[keep])
    k = np.isfinite(d).all(axis=1)
    return GenericModel(px[keep][k], o[k], d[k], image_size=(480, 360), kind="central",
                        center=np.zeros(3))


@pytest.mark.parametrize("yaw, pitch", [(0, 0), (35, -20), (70, 10), (100, 0)])
def test_view_map_equals_the_exact_map_up_to_the_edge(generic, yaw, pitch):
    view = PinholeView.make((400, 300), fov=100, yaw=yaw, pitch=pitch)
    fast = perspective_map(generic, view, cache=None)
    exact = perspective_map(generic, view, step=1, cache=None)
    assert 0.05 < exact.valid.mean()
    both = fast.valid & exact.valid
    err = np.hypot(fast.map_x - exact.map_x, fast.map_y - exact.map_y)[both]
    assert err.max() < 2 * DEFAULT_TOL
    # the two valid areas differ only where the exact source pixel is at the area's border
    differ = fast.valid != exact.valid
    assert differ.sum() <= 0.002 * exact.valid.sum() + 5
    src = np.column_stack([np.where(exact.valid, exact.map_x, fast.map_x)[differ],
                           np.where(exact.valid, exact.map_y, fast.map_y)[differ]])
    ring = 2 * DEFAULT_TOL * np.array([[1, 0], [-1, 0], [0, 1], [0, -1]])
    for p in src:
        inside = generic.in_area(p + ring)
        assert inside.any() and not inside.all()


def test_area_raster_agrees_with_the_triangulation(generic):
    rng = np.random.default_rng(4)
    p = rng.uniform([-3, -3], [483, 363], (40000, 2))
    assert np.array_equal(generic.in_area_fast(p[:, 0], p[:, 1]), generic.in_area(p))
    # points a hair either side of the calibrated area's border edges
    tri = generic._tri
    s = tri.simplices[generic._simplex_ok]
    a, b = generic.pixels[s[:, 0]], generic.pixels[s[:, 1]]
    q = (a + b) / 2 + rng.normal(scale=0.01, size=a.shape)
    assert np.array_equal(generic.in_area_fast(q[:, 0], q[:, 1]), generic.in_area(q))


def test_extension_continues_quadratics_and_cubics_exactly():
    v, u = np.mgrid[0:30, 0:40].astype(float)
    f = {2: 0.3 * u * u - 0.2 * u * v + 0.1 * v * v + u - 2,
         3: 0.01 * u ** 3 - 0.02 * v ** 3 + 0.3 * u * v + v}
    for order, z in f.items():
        grid = np.stack([z, -z], axis=2)
        cut = grid.copy()
        cut[(u - 20) ** 2 + (v - 15) ** 2 > 100] = np.nan
        out, = _extend(cut, orders=(order,))
        filled = np.isfinite(out[:, :, 0]) & np.isnan(cut[:, :, 0])
        assert filled.sum() > 100
        assert np.abs(out - grid)[filled].max() < 1e-6 * np.abs(grid).max()
        # nothing filled farther than EXTEND_LAYERS nodes (in rows and columns) out
        r = np.hypot(u - 20, v - 15)
        assert r[filled].max() <= 10 + EXTEND_LAYERS * np.sqrt(2) + 1e-9


def test_maps_of_one_view_share_their_projected_nodes(generic):
    """A finer map of a view after a coarser one projects only the nodes it adds, and is
    the map it would be alone."""
    from core.synth.maps import map_from_points, model_frame

    view = PinholeView.make((400, 300), fov=100, yaw=35, pitch=-20)
    center, Rc = model_frame(generic)
    counted = []

    def project(X):
        counted.append(len(X))
        return generic.project(X, step_done=0.05, fallback=False, table_tol=1e-3)

    def points(u, v):
        return center + view.rays(u, v) @ Rc.T

    def build(tol, nodes=None):
        counted.clear()
        table = map_from_points(generic, view.size, points, 8, tol, project,
                                inside=generic.in_area_fast, nodes=nodes)
        return table, sum(counted)

    alone, n_alone = build(DEFAULT_TOL / 20)
    nodes = {}
    _coarse, n_coarse = build(0.5, nodes)
    fine, n_fine = build(DEFAULT_TOL / 20, nodes)
    assert n_coarse > 1000 and n_fine < n_alone and n_coarse + n_fine < 1.05 * n_alone
    assert (fine.valid != alone.valid).sum() <= 2
    both = fine.valid & alone.valid
    assert np.abs(fine.map_x - alone.map_x)[both].max() < 1e-6
    assert np.abs(fine.map_y - alone.map_y)[both].max() < 1e-6
    # the first level kept with the nodes is read, never changed, by the maps built on
    # it: a coarser map after the finer one is the coarse map built alone
    again, n_again = build(0.5, nodes)
    coarse_alone, _n = build(0.5)
    assert n_again == 0
    assert np.array_equal(again.valid, coarse_alone.valid)
    v = again.valid
    assert np.abs(again.map_x - coarse_alone.map_x)[v].max() < 1e-6
    assert np.abs(again.map_y - coarse_alone.map_y)[v].max() < 1e-6
