"""SplineModel: projection, its analytic Jacobian, unprojection, files, bad input."""
import numpy as np
import pytest

from core.io.model_io import load_model, save_model
from core.models import FisheyeModel, ModelError, SplineModel, model_from_dict
from core.models.spline import base_coordinates, from_base


BASE = FisheyeModel(fx=300.0, fy=305.0, cx=320.0, cy=240.0, k1=0.02, image_size=(640, 480))


def smooth_model(seed=0, amplitude=3.0) -> SplineModel:
    """A 640×480 camera: a fisheye base plus a random smooth correction over
    stereographic coordinates (ξ = 1)."""
    rng = np.random.default_rng(seed)
    c = amplitude * rng.normal(size=(9, 11, 2))
    return SplineModel(BASE, 1.0, (-0.95, 0.95, -0.75, 0.75), c, (640, 480))


def image_points(m, n=2000, seed=1):
    w, h = m.image_size
    return np.random.default_rng(seed).uniform([0, 0], [w - 1, h - 1], (n, 2))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_unproject_then_project_returns_the_pixels(seed):
    m = smooth_model(seed)
    px = image_points(m, seed=seed)
    o, d = m.unproject(px)
    ok = np.isfinite(d).all(axis=1)
    assert ok.mean() > 0.99
    assert np.allclose(o[ok], 0.0) and np.allclose(np.linalg.norm(d[ok], axis=1), 1.0)
    depth = np.random.default_rng(seed).uniform(0.5, 20.0, ok.sum())[:, None]
    assert np.abs(m.project(d[ok] * depth) - px[ok]).max() < 1e-6


def test_project_then_unproject_returns_the_rays():
    m = smooth_model()
    d = m.unproject(image_points(m))[1]
    d = d[np.isfinite(d).all(axis=1)]
    back = m.unproject(m.project(3.0 * d))[1]
    assert np.abs(back - d).max() < 1e-8


def test_zero_correction_is_the_base():
    m = smooth_model(amplitude=0.0)
    d = m.unproject(image_points(m, 200))[1]
    assert np.abs(m.project(d) - BASE.project(d)).max() < 1e-9
    assert np.abs(d - BASE.unproject(image_points(m, 200))[1]).max() < 1e-9


def assert_point_jacobian(m, P, J):
    """d pixel / d point J (N, 2, 3) of ``m`` at points P (N, 3) against central
    differences."""
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (m.project(P + e) - m.project(P - e)) / (2 * h)
        assert np.abs(fd - J[:, :, k]).max() < 1e-5 * max(1.0, np.abs(J).max())


def test_projection_jacobian_matches_finite_differences():
    m = smooth_model()
    d = m.unproject(image_points(m, 50))[1]
    P = 4.0 * d[np.isfinite(d).all(axis=1)]
    px, J, index, w = m.project_jacobian(P)
    assert np.abs(px - m.project(P)).max() < 1e-9          # both evaluation paths agree
    assert np.allclose(w.sum(axis=1), 1.0)
    assert_point_jacobian(m, P, J)
    # the control-point derivative: moving one control point moves the pixel by its weight
    c = m.coeffs.copy()
    c.reshape(-1, 2)[index[0, 5], 1] += 1.0
    moved = m.with_coeffs(c).project(P[:1]) - px[:1]
    assert np.allclose(moved, [[0.0, w[0, 5]]], atol=1e-9)


def test_outside_the_domain_and_behind_is_nan():
    m = smooth_model()
    P = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    px = m.project(P)
    assert np.isfinite(px[0]).all() and np.isnan(px[1:]).all()
    assert np.isnan(m.unproject(np.array([[-5.0, 10.0], [700.0, 10.0]]))[1]).all()


@pytest.mark.parametrize("xi", [0.0, 0.6, 1.0, 1.8])
def test_base_coordinates_and_their_inverse(xi):
    rng = np.random.default_rng(3)
    theta = rng.uniform(0.0, np.radians(100.0 if xi >= 1 else 60.0), 200)
    phi = rng.uniform(-np.pi, np.pi, 200)
    d = np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
    q, J = base_coordinates(3.0 * d, xi, jacobian=True)
    assert np.allclose(np.linalg.norm(q, axis=1), np.sin(theta) / (np.cos(theta) + xi))
    assert np.allclose(from_base(q, xi), d, atol=1e-12)
    e = np.array([0.0, 1e-6, 0.0])
    fd = (base_coordinates(3.0 * d + e, xi) - base_coordinates(3.0 * d - e, xi)) / 2e-6
    assert np.allclose(fd, J[:, :, 1], atol=1e-6)


def test_json_round_trip_is_exact(tmp_path):
    m = smooth_model()
    path = save_model(tmp_path / "cam.json", m)
    back = load_model(path)
    assert isinstance(back, SplineModel) and back.to_dict() == m.to_dict()
    px = image_points(m, 100)
    assert np.array_equal(back.unproject(px)[1], m.unproject(px)[1], equal_nan=True)
    assert model_from_dict(m.to_dict()).knots == (11, 9)


@pytest.mark.parametrize("change, match", [
    ({"coeffs": np.zeros((3, 11, 2))}, "coeffs must have shape"),
    ({"coeffs": np.zeros((9, 11))}, "coeffs must have shape"),
    ({"domain": (1.0, -1.0, -1.0, 1.0)}, "domain"),
    ({"domain": (1.0, 2.0)}, "domain"),
    ({"base": "fisheye"}, "base"),
    ({"xi": -0.5}, "xi"),
    ({"xi": float("nan")}, "xi"),
    ({"image_size": (0, 480)}, "image_size"),
])
def test_bad_parameters_are_refused(change, match):
    d = dict(base=BASE, xi=1.0, domain=(-1, 1, -1, 1),
             coeffs=np.zeros((9, 11, 2)), image_size=(640, 480))
    d.update(change)
    with pytest.raises(ModelError, match=match):
        SplineModel(**d)


def test_bad_descriptions_are_refused():
    d = smooth_model().to_dict()
    del d["coeffs"]
    with pytest.raises(ModelError, match="spline-central"):
        model_from_dict(d)
    with pytest.raises(ModelError, match="points"):
        smooth_model().project(np.zeros((4, 2)))



def radial_model(seed=0, amplitude=3.0) -> SplineModel:
    """:func:`smooth_model` plus a random radial profile of 10 control points over the
    radii 0.15 … 0.9 of q."""
    m = smooth_model(seed, amplitude)
    r = amplitude * np.random.default_rng(seed + 10).normal(size=10)
    return SplineModel(m.base, m.xi, m.domain, m.coeffs, m.image_size, r, (0.15, 0.9))


def test_radial_profile_round_trips_and_its_jacobian_matches_finite_differences():
    m = radial_model()
    px = image_points(m, 500)
    d = m.unproject(px)[1]
    ok = np.isfinite(d).all(axis=1)
    assert ok.mean() > 0.99 and np.abs(m.project(2.0 * d[ok]) - px[ok]).max() < 1e-6
    P = 4.0 * d[ok][:60]
    pix, J, _, _ = m.project_jacobian(P)
    assert np.abs(pix - m.project(P)).max() < 1e-9          # both evaluation paths agree
    ends = np.array([[0.05, 0.0], [0.15, 0.0], [0.9, 0.0], [0.0, 0.95]])  # at and beyond the range
    assert np.abs(m.radial_correction(ends) - m.radial_correction(ends, jacobian=True)[0]).max() < 1e-12
    assert_point_jacobian(m, P, J)
    # d pixel / d radial control point: the profile is linear in them
    q = base_coordinates(P, m.xi)
    _, _, index, B = m.radial_correction(q, jacobian=True)
    r = m.radial.copy()
    r[index[0, 1]] += 1.0
    assert np.allclose(m.with_coeffs(m.coeffs, r).project(P[:1]) - pix[:1], B[0, :, 1], atol=1e-9)


def test_radial_profile_is_rotationally_symmetric_and_held_beyond_its_range():
    """Constant control points g: a displacement (ρ / ρ₁) g along q at every angle; beyond
    the range the end values hold."""
    m = smooth_model(amplitude=0.0)
    m = SplineModel(m.base, m.xi, m.domain, m.coeffs, m.image_size, np.full(6, 2.0), (0.2, 0.8))
    phi = np.linspace(-np.pi, np.pi, 13)
    for rho in (0.1, 0.5, 0.85):
        q = rho * np.column_stack([np.cos(phi), np.sin(phi)])
        assert np.allclose(m.radial_correction(q), q * 2.0 / 0.8, atol=1e-12)


def test_radial_profile_file_round_trip(tmp_path):
    m = radial_model()
    back = load_model(save_model(tmp_path / "cam.json", m))
    assert back.to_dict() == m.to_dict() and back.radial.size == 10
    px = image_points(m, 100)
    assert np.array_equal(back.unproject(px)[1], m.unproject(px)[1], equal_nan=True)
    assert "radial" not in smooth_model().to_dict()        # files without one stay as they were


@pytest.mark.parametrize("change, match", [
    ({"radial": np.zeros(3)}, "radial profile"),
    ({"radial": np.zeros(6), "radial_range": (0.5, 0.5)}, "radial_range"),
    ({"radial": np.zeros(6), "radial_range": (-0.1, 0.5)}, "radial_range"),
    ({"radial": np.full(6, np.nan)}, "radial"),
])
def test_bad_radial_profiles_are_refused(change, match):
    d = dict(base=BASE, xi=1.0, domain=(-1, 1, -1, 1),
             coeffs=np.zeros((9, 11, 2)), image_size=(640, 480))
    d.update(change)
    with pytest.raises(ModelError, match=match):
        SplineModel(**d)
