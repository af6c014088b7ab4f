"""Curve fits of analytic flow curves: pinhole rotation curves are exact conics, pinhole
translation curves exact lines; fisheye and catadioptric curves fall to splines by the rule."""
import numpy as np
import pytest

from core.errors import RaycalError
from core.geometry import rotation_about
from core.selfcal.errors import SelfCalibrationError
from core.selfcal.flow_fit import ellipse_distance, fit_curve, fit_ellipse, fit_line, fit_points, fit_spline
from core.sim import make_camera

SIZE = (320, 240)
AXIS = np.array([0.15, -0.1, 1.0])


def rotation_curve(cam, start, n=90, turns=1.0, axis=AXIS):
    """Pixels (n, 2) seeing the rotations of start's ray about axis, once around (or a part)."""
    _, d = cam.unproject(np.asarray(start, float)[None])
    th = np.linspace(0, 2 * np.pi * turns, n, endpoint=turns < 1)
    return cam.project(np.einsum("kab,b->ka", np.array([rotation_about(axis, t) for t in th]), d[0]))


def translation_curve(cam, start, t=(0.3, 0.1, 1.0), n=60):
    """Pixels (n, 2) of a scene point on start's ray (depths 2 … 40) as the camera moves along t."""
    _, d = cam.unproject(np.asarray(start, float)[None])
    X = 4.0 * d[0]
    s = np.linspace(-3.0, 3.5, n)[:, None]
    return cam.project(X - s * np.asarray(t))


def _dense_distance(points, curve):
    """Distance (n,) of points to a densely sampled true curve (m, 2) (polyline)."""
    a, d = curve[:-1], np.diff(curve, axis=0)
    rel = points[:, None] - a[None]
    t = np.clip(np.einsum("mnk,nk->mn", rel, d) / np.einsum("nk,nk->n", d, d), 0, 1)
    return np.min(np.linalg.norm(rel - t[..., None] * d[None], axis=2), axis=1)


@pytest.mark.parametrize("start", [(190.0, 120.0), (230.0, 90.0), (120.0, 60.0)])
def test_pinhole_rotation_curves_are_fitted_exactly_by_ellipses(start):
    cam = make_camera("pinhole", SIZE, k1=0.0, k2=0.0)
    full = rotation_curve(cam, start)
    assert np.isfinite(full).all()
    for pix in (full, rotation_curve(cam, start, 30, turns=0.35)):          # closed, and an arc
        fit = fit_ellipse(pix)
        assert fit.form == "ellipse" and fit.rms < 2e-3
        truth = rotation_curve(cam, start, 4000)
        assert _dense_distance(fit_points(fit, 100), truth).max() < 5e-3
    assert fit_curve(full, "rotation", closed=True, tol=0.01).form == "ellipse"


@pytest.mark.parametrize("kind", ["parabolic", "hyperbolic"])
def test_unified_model_rotation_curves_are_exact_conics(kind):
    """A cone about the centre cuts the unified model's viewing sphere in a circle, which
    the model images in perspective from its second centre: a conic. ξ = 1 (stereographic)
    even gives circles."""
    cam = make_camera(kind, SIZE)
    fit = fit_ellipse(rotation_curve(cam, (cam.cx + 60.0, cam.cy + 70.0), 120))
    assert fit.rms < 1e-3
    if kind == "parabolic":
        assert abs(fit.params[2] / fit.params[3] - 1) < 1e-4


def test_fisheye_rotation_curves_are_splines_by_a_tight_rule():
    cam = make_camera("fisheye", SIZE)
    tilted = np.array([1.0, 0.0, 0.8])         # an axis 51° off the optical axis, a 30° cone
    start = cam.project((rotation_about((0, 1, 0), -0.52) @ tilted)[None])[0]
    pix = rotation_curve(cam, start, 120, axis=tilted)
    assert np.isfinite(pix).all()
    ellipse = fit_ellipse(pix)
    fit = fit_curve(pix, "rotation", closed=True, tol=0.02)
    assert ellipse.rms > 0.02 and fit.form == "spline" and fit.rms < 0.02
    truth = rotation_curve(cam, start, 4000, axis=tilted)
    assert _dense_distance(fit_points(fit, 300), truth).max() < 0.05
    assert np.allclose(fit_points(fit, 5)[0], fit_points(fit, 5)[-1], atol=1e-6)    # periodic


def test_translation_curves_are_lines_for_pinholes_only():
    pin = make_camera("pinhole", SIZE, k1=0.0, k2=0.0)
    pix = translation_curve(pin, (220.0, 80.0))
    pix = pix[pin.in_image(pix)]
    line = fit_curve(pix, "translation")
    assert line.form == "line" and line.rms < 1e-6
    assert np.abs(ellipse_distance(fit_ellipse(pix[::3]).params, pix)).max() >= 0.0      # fits, any residual
    fish = make_camera("fisheye", SIZE)
    pix = translation_curve(fish, (250.0, 60.0))
    pix = pix[np.isfinite(pix).all(axis=1)]
    assert fit_line(pix).rms > 0.3
    fit = fit_curve(pix, "translation", tol=0.2)
    assert fit.form == "spline" and fit.rms < 0.1
    assert fit_curve(pix, "translation", form="line").form == "line"        # the override


def test_spline_smoothing_follows_the_noise_level():
    cam = make_camera("fisheye", SIZE)
    truth = rotation_curve(cam, (cam.cx + 50.0, cam.cy - 40.0), 2000)
    pix = rotation_curve(cam, (cam.cx + 50.0, cam.cy - 40.0), 150)
    noisy = pix + np.random.default_rng(0).normal(0, 0.3, pix.shape)
    fit = fit_spline(noisy, closed=True, smooth_px=0.3)
    assert 0.15 < fit.rms < 0.45
    assert np.sqrt(np.mean(_dense_distance(fit_points(fit, 400), truth) ** 2)) < 0.15


def test_bad_fits_are_refused_with_one_line_reasons():
    pts = np.column_stack([np.arange(10.0), 2 * np.arange(10.0)])
    cases = [lambda: fit_ellipse(pts[:3]), lambda: fit_line(pts[:1]), lambda: fit_spline(pts[:4], False),
             lambda: fit_curve(pts, "spin"), lambda: fit_curve(pts, "rotation", form="circle"),
             lambda: fit_ellipse(np.full((8, 2), np.nan))]
    for case in cases:
        with pytest.raises(SelfCalibrationError) as err:
            case()
        assert isinstance(err.value, RaycalError) and "\n" not in str(err.value)
