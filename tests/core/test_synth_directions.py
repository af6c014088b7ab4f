"""The direction table that makes views of generic models fast agrees with the model's
own search-based projection, up to the rim of the calibrated area."""
from __future__ import annotations

import numpy as np
import pytest

from core.models import GenericModel
from core.sim.cameras import make_camera
from core.synth.directions import DirectionTable
from core.synth.panorama import PanoramaView, panorama_map


@pytest.fixture(scope="module")
def fisheye_and_generic():
    fe = make_camera("fisheye", image_size=(320, 240))
    uu, vv = np.meshgrid(np.arange(0, 320, 5.0), np.arange(0, 240, 5.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = fe.unproject(px)
    k = np.isfinite(d).all(axis=1)
    return fe, GenericModel(px[k], o[k], d[k], image_size=(320, 240), kind="central",
                            center=np.zeros(3))


def test_table_projection_equals_search(fisheye_and_generic):
    _, gen = fisheye_and_generic
    table = DirectionTable(gen)
    rng = np.random.default_rng(0)
    px = rng.random((400, 2)) * [319, 239]
    _, d = gen.unproject(px)
    d = d[np.isfinite(d).all(axis=1)]
    X = d * rng.uniform(0.5, 20, (len(d), 1))
    q_table, q_search = table.project(X), gen.project(X)
    both = np.isfinite(q_table).all(axis=1) & np.isfinite(q_search).all(axis=1)
    assert both.mean() > 0.99
    assert np.abs(q_table - q_search)[both].max() < 0.01
    behind = table.project(np.array([[0.0, 0.0, -1.0], [np.nan, 0, 1]]))
    assert np.isnan(behind).all()


def test_generic_panorama_matches_the_true_camera_to_the_rim(fisheye_and_generic):
    """Equirectangular panorama of the generic model vs of the fisheye it was made from
    (the principal point is the image centre, so both camera frames agree)."""
    fe, gen = fisheye_and_generic
    pano = PanoramaView.make("equirectangular", (240, 120), hfov=360)
    a = panorama_map(fe, pano, step=1, cache=None)
    b = panorama_map(gen, pano, cache=None)
    # the generic model ends at its outermost calibrated pixels: a thinner valid area
    assert b.valid.sum() > 0.95 * a.valid.sum() and not (b.valid & ~a.valid).any()
    both = a.valid & b.valid
    assert np.hypot(a.map_x - b.map_x, a.map_y - b.map_y)[both].max() < 0.05
