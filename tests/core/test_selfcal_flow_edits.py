"""Flow-curve edits as data (core.selfcal.flow_edits): each returns a new MotionFlow with
the changed curves marked edited, leaves its input alone, keeps Θ in step with the closed
hop chains, and refuses bad input with a one-line FlowEditError. Fits are checked on
exact curves (exact parameters) and on noisy ones (RMS ≈ the noise)."""
from __future__ import annotations

import numpy as np
import pytest

from core.errors import RaycalError
from core.selfcal import flow_edits as fe
from core.selfcal.flow_curves import FlowCurve, MotionFlow

ELLIPSE = (320.0, 240.0, 150.0, 90.0, 0.4)   # u, v, a, b, angle rad


def ellipse_points(n_hops: float, params=ELLIPSE, phase=0.0, count=None):
    """A closed hop chain: one pixel every 2π / n_hops of the ellipse's parameter."""
    u, v, a, b, phi = params
    k = np.arange(count or int(np.ceil(n_hops)) + 1)
    t = phase + 2 * np.pi * k / n_hops
    c, s = np.cos(phi), np.sin(phi)
    x, y = a * np.cos(t), b * np.sin(t)
    return np.column_stack([u + c * x - s * y, v + s * x + c * y])


@pytest.fixture
def flow():
    closed = FlowCurve(ellipse_points(12.5), "rot1", closed=True, hop_count=12.5)
    inner = FlowCurve(ellipse_points(12.5, (320, 240, 60, 36, 0.4)), "rot1", closed=True,
                      hop_count=12.5)
    arc = FlowCurve(ellipse_points(12.5, phase=0.3, count=6), "rot1")
    return MotionFlow("rot1", "rotation", (closed, inner, arc), centre=np.array([320.0, 240.0]),
                      theta=2 * np.pi / 12.5)


def test_delete_keeps_the_input_and_theta_follows_the_closed_chains(flow):
    out = fe.delete_curve(flow, 2)
    assert len(out.curves) == 2 and len(flow.curves) == 3
    assert out.curves[0] is flow.curves[0]
    assert out.theta == pytest.approx(2 * np.pi / 12.5, rel=1e-12)   # an open arc: Θ unchanged
    one = fe.set_closed(flow, 1, True, hop_count=10.0)
    assert one.theta == pytest.approx(np.mean([2 * np.pi / 12.5, 2 * np.pi / 10.0]), rel=1e-12)
    assert one.curves[1].edited and not one.curves[0].edited
    none = fe.delete_curve(fe.delete_curve(flow, 0), 0)
    assert none.theta is None                                        # no closed chain left


def test_split_and_merge_are_ordered_and_inverse_in_pixels(flow):
    s = fe.split_curve(flow, 0, 5)
    assert len(s.curves) == 4
    a, b = s.curves[0], s.curves[1]
    assert len(a.pixels) == 5 and len(b.pixels) == len(flow.curves[0].pixels) - 5
    assert a.edited and b.edited and not a.closed and a.hop_count is None and a.hops
    assert s.theta == pytest.approx(2 * np.pi / 12.5)                 # the inner closed chain
    m = fe.merge_curves(s, 0, 1)
    assert len(m.curves) == 3
    np.testing.assert_allclose(m.curves[0].pixels, flow.curves[0].pixels, atol=0)
    assert not m.curves[0].hops and m.curves[0].edited
    m2 = fe.merge_curves(flow, 2, 0)                   # ordered: curve 2 first, at place 0
    np.testing.assert_allclose(m2.curves[0].pixels[:6], flow.curves[2].pixels, atol=0)
    assert [len(c.pixels) for c in m2.curves][1:] == [len(flow.curves[1].pixels)]


def test_redraw_move_centre_and_closing(flow):
    pts = ellipse_points(40.0, (300, 250, 100, 80, 0.0))
    r = fe.redraw_curve(flow, 2, pts)
    c = r.curves[2]
    assert not c.hops and c.hop_count is None and c.fit is None and c.edited
    np.testing.assert_allclose(c.pixels, pts, atol=0)
    m = fe.move_centre(flow, (330.5, 236.0))
    np.testing.assert_allclose(m.centre, [330.5, 236.0], atol=0)
    assert m.curves == flow.curves and fe.move_centre(flow, None).centre is None
    opened = fe.set_closed(flow, 0, False)
    assert not opened.curves[0].closed and opened.curves[0].hop_count is None
    assert opened.theta == pytest.approx(2 * np.pi / 12.5)          # the inner one still counts


@pytest.mark.parametrize("edit, message", [
    (lambda f: fe.delete_curve(f, 7), "no curve 7"),
    (lambda f: fe.split_curve(f, 2, 1), "splits at"),
    (lambda f: fe.merge_curves(f, 1, 1), "itself"),
    (lambda f: fe.redraw_curve(f, 0, [[1.0, np.nan], [2.0, 3.0]]), "finite"),
    (lambda f: fe.redraw_curve(f, 0, [[1.0, 2.0]]), "at least 2"),
    (lambda f: fe.set_closed(f, 0, True, hop_count=1.5), "above 2"),
    (lambda f: fe.set_closed(f, 0, False, hop_count=12.0), "open curve"),
    (lambda f: fe.set_closed(fe.redraw_curve(f, 2, f.curves[0].pixels), 2, True, 12.0), "hop chain"),
    (lambda f: fe.refit(f, 2, "circle"), "unknown curve form"),
    (lambda f: fe.refit(fe.split_curve(f, 2, 2), 2, "ellipse"), "at least 5"),
    (lambda f: fe.move_centre(f, (1.0, 2.0, 3.0)), "centre pixel"),
])
def test_bad_edits_are_refused_with_a_reason(flow, edit, message):
    with pytest.raises(fe.FlowEditError, match=message) as e:
        edit(flow)
    assert isinstance(e.value, RaycalError) and "\n" not in str(e.value)


def test_translations_have_no_closed_curves(flow):
    tr = MotionFlow("tr1", "translation", (FlowCurve(np.array([[0.0, 0], [5, 1], [9, 2]]), "tr1"),))
    with pytest.raises(fe.FlowEditError, match="only a rotation"):
        fe.set_closed(tr, 0, True)


def test_ellipse_fit_is_exact_on_an_exact_curve_and_reports_the_noise(flow):
    f = fe.refit(flow, 0).curves[0].fit
    assert f.form == "ellipse"
    u, v, a, b, phi = f.params
    np.testing.assert_allclose([u, v, a, b], ELLIPSE[:4], atol=2e-3)
    assert abs(np.angle(np.exp(2j * (phi - ELLIPSE[4])))) < 1e-4       # the axis, mod π
    assert f.rms < 1e-2
    rng = np.random.default_rng(4)
    dense = ellipse_points(400.0)
    noisy = fe.redraw_curve(flow, 0, dense + rng.normal(0, 0.5, dense.shape))
    g = fe.refit(noisy, 0, "ellipse").curves[0].fit
    assert 0.3 < g.rms < 0.7                                  # 0.5 px normal noise, 2D → ≈ 0.5
    np.testing.assert_allclose(g.params[:4], ELLIPSE[:4], atol=0.5)


def test_line_and_spline_fits():
    rng = np.random.default_rng(1)
    t = np.linspace(0, 200, 40)
    line = np.column_stack([10 + 0.6 * t, 30 + 0.8 * t])
    tr = MotionFlow("tr1", "translation", (FlowCurve(line, "tr1"),))
    f = fe.refit(tr, 0, "line").curves[0].fit
    np.testing.assert_allclose(abs(f.params[2:] @ [0.6, 0.8]), 1.0, atol=1e-6)
    assert f.rms < 1e-3
    noisy = MotionFlow("tr1", "translation", (FlowCurve(line + rng.normal(0, 0.3, line.shape), "tr1"),))
    assert 0.1 < fe.refit(noisy, 0, "line").curves[0].fit.rms < 0.5
    curve = ellipse_points(60.0, (300, 200, 120, 70, 0.2))[:-1]
    closed = MotionFlow("r", "rotation", (FlowCurve(curve, "r", hops=False, closed=True),))
    s = fe.refit(closed, 0, "spline").curves[0].fit
    assert s.form == "spline" and s.params.shape[1] == 2 and s.rms < 0.6
    assert fe.refit(tr, 0).curves[0].fit.form == "line"       # the fitting rule: a straight one
    assert fe.refit(closed, 0).curves[0].fit.form == "ellipse"
