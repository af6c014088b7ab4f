"""The user's edits of flow curves, as data: pure functions ``MotionFlow → MotionFlow``.

    flow = delete_curve(flow, 3)
    flow = split_curve(flow, 0, 12)           # curve 0 → pixels[:12], pixels[12:]
    flow = merge_curves(flow, 1, 4)           # curve 1 then curve 4, one curve
    flow = redraw_curve(flow, 2, points)      # (n, 2) px drawn by the user
    flow = move_centre(flow, (320.0, 241.5))
    flow = set_closed(flow, 0, True, hop_count=17.4)
    flow = refit(flow, 0)                     # ellipse / line / spline

Every function returns a new :class:`MotionFlow` (the input is not changed); a changed
curve has ``edited=True``; bad input raises :class:`FlowEditError` (one line). Θ per
hop (``MotionFlow.theta``, rad) follows the closed curves' hop counts:
the mean of 2π / N over the closed hop chains (:func:`hop_theta`).
Pixels are (u, v) px, origin at the centre of the top-left pixel.
"""
from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from scipy.interpolate import splev, splprep
from scipy.spatial import cKDTree

from .errors import SelfCalibrationError
from .flow_curves import CURVE_FORMS, CurveFit, FlowCurve, MotionFlow

#: samples of a fitted form when measuring the pixels' distances to it
FIT_SAMPLES = 2000


class FlowEditError(SelfCalibrationError):
    """An edit that cannot be applied (one-line reason); the flow is unchanged."""


def _curve(flow: MotionFlow, index: int) -> FlowCurve:
    if not 0 <= index < len(flow.curves):
        raise FlowEditError(f"{flow.name} has no curve {index} (it has {len(flow.curves)})")
    return flow.curves[index]


def _points(pixels, what: str, at_least: int) -> np.ndarray:
    p = np.asarray(pixels, float)
    if p.ndim != 2 or p.shape[1] != 2 or not np.isfinite(p).all():
        raise FlowEditError(f"{what} must be an (n, 2) array of finite pixels")
    if len(p) < at_least:
        raise FlowEditError(f"{what} needs at least {at_least} pixels, got {len(p)}")
    return p.copy()


def hop_theta(curves) -> float | None:
    """Θ per hop (rad): mean of 2π / hop_count over the closed hop chains; None if none."""
    n = [c.hop_count for c in curves if c.closed and c.hops and c.hop_count]
    return float(np.mean(2 * np.pi / np.asarray(n, float))) if n else None


def _counts(c: FlowCurve) -> bool:
    return bool(c.closed and c.hops and c.hop_count)


def _with(flow: MotionFlow, curves, touched) -> MotionFlow:
    """``flow`` with ``curves``; Θ re-computed when an edit ``touched`` (old and new curves)
    a closed hop chain, else kept (the matching's Θ may rest on more than the curves)."""
    curves = tuple(curves)
    theta = flow.theta
    if flow.kind == "rotation" and any(_counts(c) for c in touched):
        theta = hop_theta(curves)
    return replace(flow, curves=curves, theta=theta)


def _replace(flow: MotionFlow, index: int, *new: FlowCurve) -> MotionFlow:
    cs = list(flow.curves)
    old = cs[index]
    cs[index:index + 1] = new
    return _with(flow, cs, (old, *new))


def delete_curve(flow: MotionFlow, index: int) -> MotionFlow:
    """The flow without curve ``index``."""
    _curve(flow, index)
    return _replace(flow, index)


def split_curve(flow: MotionFlow, index: int, at: int) -> MotionFlow:
    """Curve ``index`` cut before pixel ``at``: ``pixels[:at]`` and ``pixels[at:]`` (each
    ≥ 2 pixels, open, unfitted), in its place."""
    c = _curve(flow, index)
    if not 2 <= at <= len(c.pixels) - 2:
        raise FlowEditError(f"a curve of {len(c.pixels)} pixels splits at 2..{len(c.pixels) - 2}, "
                            f"not at {at}")
    parts = (c.pixels[:at].copy(), c.pixels[at:].copy())
    return _replace(flow, index, *(replace(c, pixels=p, closed=False, hop_count=None, fit=None,
                                           edited=True) for p in parts))


def merge_curves(flow: MotionFlow, first: int, second: int) -> MotionFlow:
    """Curve ``first`` followed by curve ``second`` as one open, unfitted curve, at the place
    of the earlier of the two. The join is no hop, so the result samples the curve
    (``hops=False``)."""
    a, b = _curve(flow, first), _curve(flow, second)
    if first == second:
        raise FlowEditError("a curve cannot be merged with itself")
    joined = FlowCurve(np.vstack([a.pixels, b.pixels]), motion=flow.name, hops=False,
                       edited=True)
    cs = list(flow.curves)
    cs[min(first, second)] = joined
    del cs[max(first, second)]
    return _with(flow, cs, (a, b))


def redraw_curve(flow: MotionFlow, index: int, points) -> MotionFlow:
    """Curve ``index``'s pixels replaced by user-drawn ``points`` (n ≥ 2, (n, 2) px): a
    sampled curve (``hops=False``, no hop count), closed if it was, unfitted."""
    c = _curve(flow, index)
    p = _points(points, "a redrawn curve", 2)
    return _replace(flow, index, replace(c, pixels=p, hops=False, hop_count=None, fit=None,
                                         edited=True))


def move_centre(flow: MotionFlow, uv) -> MotionFlow:
    """The centre pixel (rotation) or focus of expansion (translation) moved to ``uv``
    (2,) px; None removes it (outside the image, unknown)."""
    if uv is None:
        return replace(flow, centre=None)
    p = _points(np.reshape(np.asarray(uv, float), (1, -1)), "a centre pixel", 1)
    return replace(flow, centre=p[0])


def set_closed(flow: MotionFlow, index: int, closed: bool, hop_count: float | None = None
               ) -> MotionFlow:
    """Curve ``index`` marked closed (``hop_count``: hops once around, fractional, > 2, only
    for a hop chain) or open (no hop count). Θ follows (:func:`hop_theta`)."""
    c = _curve(flow, index)
    if not closed and hop_count is not None:
        raise FlowEditError("an open curve has no hop count")
    if hop_count is not None:
        if not c.hops:
            raise FlowEditError("only a hop chain has a hop count (this curve was fused, "
                                "interpolated or redrawn)")
        if not (np.isfinite(hop_count) and hop_count > 2):
            raise FlowEditError(f"a hop count must be a number above 2, got {hop_count}")
        hop_count = float(hop_count)
    if closed and flow.kind != "rotation":
        raise FlowEditError("only a rotation has closed flow curves")
    return _replace(flow, index, replace(c, closed=bool(closed), hop_count=hop_count,
                                         edited=True))


def _distances(pixels: np.ndarray, samples: np.ndarray) -> np.ndarray:
    return cKDTree(samples).query(pixels)[0]


def fit_ellipse(pixels: np.ndarray) -> CurveFit:
    """Least-squares ellipse (OpenCV) of ≥ 5 pixels: params (u, v, a, b, angle of a rad)."""
    (u, v), (w, h), ang = cv2.fitEllipse(pixels.astype(np.float32))
    a, b, phi = (w / 2, h / 2, np.radians(ang)) if w >= h else (h / 2, w / 2, np.radians(ang + 90))
    t = np.linspace(0, 2 * np.pi, FIT_SAMPLES, endpoint=False)
    c, s = np.cos(phi), np.sin(phi)
    x, y = a * np.cos(t), b * np.sin(t)
    samples = np.column_stack([u + c * x - s * y, v + s * x + c * y])
    rms = float(np.sqrt(np.mean(_distances(pixels, samples) ** 2)))
    return CurveFit("ellipse", np.array([u, v, a, b, phi], float), rms)


def fit_line(pixels: np.ndarray) -> CurveFit:
    """Least-squares line (OpenCV) of ≥ 2 pixels: params (u, v, du, dv), unit direction."""
    du, dv, u, v = cv2.fitLine(pixels.astype(np.float32), cv2.DIST_L2, 0, 0.01, 0.01).ravel()
    d = np.array([du, dv], float) / np.hypot(du, dv)
    off = pixels - [u, v]
    rms = float(np.sqrt(np.mean((off[:, 0] * d[1] - off[:, 1] * d[0]) ** 2)))
    return CurveFit("line", np.array([u, v, d[0], d[1]], float), rms)


def fit_spline(pixels: np.ndarray, closed: bool, smoothing_px: float = 0.5) -> CurveFit:
    """Cubic smoothing spline (scipy) of ≥ 4 distinct pixels, periodic when ``closed``:
    params (m, 2) control points px; residual about ``smoothing_px`` RMS at most."""
    keep = np.r_[True, np.any(np.diff(pixels, axis=0) != 0, axis=1)]
    p = pixels[keep]
    if closed and len(p) > 1 and np.allclose(p[0], p[-1]):
        p = p[:-1]
    if len(p) < 4:
        raise FlowEditError("a spline needs at least 4 distinct pixels")
    tck, _u = splprep(p.T, s=len(p) * smoothing_px ** 2, per=int(closed), quiet=2)
    samples = np.column_stack(splev(np.linspace(0, 1, FIT_SAMPLES), tck))
    rms = float(np.sqrt(np.mean(_distances(p, samples) ** 2)))
    return CurveFit("spline", np.column_stack(tck[1]), rms)


def fit_curve(curve: FlowCurve, form: str) -> CurveFit:
    """``curve``'s pixels fitted by ``form`` (one of :data:`CURVE_FORMS`)."""
    if form not in CURVE_FORMS:
        raise FlowEditError(f"unknown curve form {form!r}; known: {', '.join(CURVE_FORMS)}")
    need = {"ellipse": 5, "line": 2, "spline": 4}[form]
    p = _points(curve.pixels, f"an {form} fit" if form == "ellipse" else f"a {form} fit", need)
    try:
        if form == "ellipse":
            return fit_ellipse(p)
        return fit_line(p) if form == "line" else fit_spline(p, curve.closed)
    except (cv2.error, ValueError, TypeError) as e:
        raise FlowEditError(f"the {form} fit failed: {str(e).strip().splitlines()[-1]}") from None


def default_form(flow: MotionFlow, curve: FlowCurve) -> str:
    """The curve's current form, else an ellipse for a rotation and a spline otherwise."""
    if curve.fit is not None:
        return curve.fit.form
    return "ellipse" if flow.kind == "rotation" else "spline"


def refit(flow: MotionFlow, index: int, form: str | None = None) -> MotionFlow:
    """Curve ``index`` re-fitted by ``form`` (default :func:`default_form`)."""
    c = _curve(flow, index)
    fit = fit_curve(c, form or default_form(flow, c))
    return _replace(flow, index, replace(c, fit=fit, edited=True))
