"""GenericModel: a ray field interpolated between calibrated pixels, projected by search.

Ground truth comes from simulated cameras of every kind (core.sim)."""
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from core.models import GenericModel, ModelError, model_from_dict
from core.sim import camera_geometry, make_camera

KIND_CAMERAS = {"central": "fisheye", "axial": "spherical-axial", "noncentral": "hyperbolic-offaxis"}


def sample_grid(camera, nu=40, nv=30):
    """Pixels of an nu x nv grid over the image that have a ray, with those rays."""
    w, h = camera.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, nu), np.linspace(0, h - 1, nv))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = camera.unproject(px)
    ok = np.isfinite(d).all(axis=1)
    return px[ok], o[ok], d[ok]


def fit_generic(camera, nu=40, nv=30, **kw):
    px, o, d = sample_grid(camera, nu, nv)
    g = camera_geometry(camera)
    return GenericModel(px, o, d, camera.image_size, kind=g["kind"], center=g.get("center"),
                        axis_point=g.get("axis_point"), axis_dir=g.get("axis_dir"), **kw)


_MODELS = {}


def model_of(kind):
    if kind not in _MODELS:
        cam = make_camera(KIND_CAMERAS[kind])
        _MODELS[kind] = (cam, fit_generic(cam))
    return _MODELS[kind]


def line_distance(o, d, X):
    """(N,) distance of points X from the lines (o, d)."""
    w = X - o
    return np.linalg.norm(w - np.einsum("ij,ij->i", w, d)[:, None] * d, axis=1)


@pytest.mark.parametrize("kind", ["central", "axial", "noncentral"])
def test_exact_at_calibrated_pixels(kind):
    cam, m = model_of(kind)
    o, d = m.unproject(m.pixels)
    d0 = m.directions / np.linalg.norm(m.directions, axis=1, keepdims=True)
    assert np.abs(d - d0).max() < 1e-12
    # same line: the true origin lies on the interpolated ray
    assert line_distance(o, d, m.origins).max() < 1e-9
    assert m.kind == kind


def test_interpolation_accuracy_fisheye():
    """40x30 samples of a 200° fisheye: rays at random pixels within 0.01° of the truth."""
    cam, m = model_of("central")
    rng = np.random.default_rng(0)
    px = rng.uniform([0, 0], np.array(cam.image_size) - 1, (3000, 2))
    px = px[m.in_area(px)]
    assert len(px) > 1000
    _, d = m.unproject(px)
    _, dt = cam.unproject(px)
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d, dt), -1, 1)))
    assert np.isfinite(ang).all()
    assert ang.max() < 0.01


@pytest.mark.parametrize("kind", ["axial", "noncentral"])
def test_interpolation_accuracy_noncentral(kind):
    """Mirror cameras: interpolated rays close to the true rays (angle and position)."""
    cam, m = model_of(kind)
    rng = np.random.default_rng(1)
    px = rng.uniform([0, 0], np.array(cam.image_size) - 1, (3000, 2))
    px = px[m.in_area(px)]
    o, d = m.unproject(px)
    ot, dt = cam.unproject(px)
    ok = np.isfinite(dt).all(axis=1)
    ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d[ok], dt[ok]), -1, 1)))
    assert np.median(ang) < 0.01 and np.percentile(ang, 99) < 0.2
    # the interpolated ray passes near the true ray's point 10 units out
    assert np.median(line_distance(o[ok], d[ok], ot[ok] + 10 * dt[ok])) < 2e-3


@pytest.mark.parametrize("kind", ["central", "axial", "noncentral"])
@settings(derandomize=True, max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.filter_too_much])
@given(u=st.floats(0, 639), v=st.floats(0, 479), lam=st.floats(0.5, 50.0))
def test_project_unproject_round_trip(kind, u, v, lam):
    """Central: any point in front. Axial/non-central: the interpolated origins are
    canonical points (on the axis, or nearest to all rays) inside the mirror, where
    rays cross; a point is imaged by one pixel only beyond the caustic, so λ >= 5."""
    _, m = model_of(kind)
    px = np.array([[u, v]])
    assume(m.in_area(px)[0])
    o, d = m.unproject(px)
    back = m.project(o + (lam if kind == "central" else 4.5 + lam) * d)
    assert np.abs(back - px).max() < 1e-9


def test_nan_outside_calibrated_area():
    """Two separate patches of calibrated pixels: the gap between them is not calibrated."""
    cam = make_camera("pinhole")
    uu, vv = np.meshgrid(np.arange(40.0, 200.0, 16), np.arange(100.0, 380.0, 16))
    left = np.column_stack([uu.ravel(), vv.ravel()])
    px = np.vstack([left, left + [400.0, 0.0]])
    o, d = cam.unproject(px)
    m = GenericModel(px, o, d, cam.image_size, kind="central", center=np.zeros(3))
    gap = np.array([[300.0, 240.0], [250.0, 150.0]])
    outside = np.array([[10.0, 10.0], [630.0, 470.0], [100.0, 470.0]])
    inside = np.array([[100.0, 200.0], [500.0, 300.0]])
    for q in (gap, outside):
        oo, dd = m.unproject(q)
        assert np.isnan(oo).all() and np.isnan(dd).all()
        assert not m.in_area(q).any()
        # a point on the true ray of such a pixel is not imaged by the model
        _, dt = cam.unproject(q)
        assert np.isnan(m.project(5 * dt)).all()
    assert np.isfinite(m.unproject(inside)[1]).all()
    assert np.isfinite(m.project(5 * cam.unproject(inside)[1])).all()
    # behind the camera: not imaged
    assert np.isnan(m.project(-5 * cam.unproject(inside)[1])).all()


def test_max_edge_controls_the_area():
    cam = make_camera("pinhole")
    uu, vv = np.meshgrid(np.arange(40.0, 200.0, 16), np.arange(100.0, 380.0, 16))
    left = np.column_stack([uu.ravel(), vv.ravel()])
    px = np.vstack([left, left + [400.0, 0.0]])
    o, d = cam.unproject(px)
    m = GenericModel(px, o, d, cam.image_size, kind="central", center=np.zeros(3),
                     max_edge=1000.0)
    assert m.in_area([[300.0, 240.0]]).all()


@pytest.mark.parametrize("kind", ["central", "axial", "noncentral"])
def test_json_round_trip_is_exact(kind):
    _, m = model_of(kind)
    m2 = model_from_dict(json.loads(json.dumps(m.to_dict())))
    assert isinstance(m2, GenericModel) and m2.kind == m.kind
    for name in ("pixels", "origins", "directions"):
        assert np.array_equal(getattr(m2, name), getattr(m, name))
    assert m2.to_dict() == m.to_dict()
    q = np.array([[320.3, 240.7], [200.1, 300.2]])
    for a, b in zip(m.unproject(q), m2.unproject(q)):
        assert np.array_equal(a, b, equal_nan=True)


def test_project_1000_points_of_a_large_model():
    """Thousands of calibrated rays: project 1000 points exactly (10k and timings:
    benchmarks/bench_generic_model.py)."""
    cam = make_camera("hyperbolic-offaxis")
    m = fit_generic(cam, 80, 60)
    assert len(m.pixels) > 2000
    rng = np.random.default_rng(2)
    px = rng.uniform([0, 0], [639, 479], (3000, 2))
    px = px[m.in_area(px)][:1000]
    o, d = m.unproject(px)
    back = m.project(o + rng.uniform(2, 30, (len(px), 1)) * d)
    assert np.abs(back - px).max() < 1e-7


@pytest.mark.parametrize("change, message", [
    (dict(kind="weird"), "kind"),
    (dict(kind="central", center=None), "center"),
    (dict(kind="axial"), "axis"),
    (dict(pixels=np.zeros((2, 2)), origins=np.zeros((2, 3)), directions=np.ones((2, 3))), "at least 3"),
    (dict(pixels=np.array([[0.0, 0], [1, 1], [2, 2], [3, 3]]), origins=np.zeros((4, 3)),
          directions=np.ones((4, 3))), "collinear"),
    (dict(directions=np.full((5, 3), np.nan)), "finite"),
    (dict(directions=np.zeros((5, 3))), "nonzero"),
    (dict(origins=np.zeros((4, 3))), "same length"),
    (dict(pixels=np.array([[0.0, 0], [0, 0], [1, 0], [0, 1], [1, 1]])), "distinct"),
    (dict(max_edge=-1.0), "max_edge"),
    (dict(image_size=(0, 10)), "image_size"),
])
def test_invalid_parameters_are_rejected(change, message):
    good = dict(pixels=np.array([[0.0, 0], [10, 0], [0, 10], [10, 10], [5, 4]]),
                origins=np.zeros((5, 3)), directions=np.tile([0.0, 0, 1], (5, 1)),
                image_size=(20, 20), kind="central", center=np.zeros(3))
    good.update(change)
    with pytest.raises(ModelError, match=message):
        GenericModel(**good)
