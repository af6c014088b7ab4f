"""The user's edits of flow curves, as data: pure functions ``MotionFlow → MotionFlow``.

    flow = delete_curve(flow, 3)
    flow = split_curve(flow, 0, 12)           # curve 0 → pixels[:12], pixels[12:]
    flow = merge_curves(flow, 1, 4)           # curve 1 then curve 4, one curve
    flow = redraw_curve(flow, 2, points)      # (n, 2) px drawn by the user
    flow = move_centre(flow, (320.0, 241.5))
    flow = set_closed(flow, 0, True, hop_count=17.4)
    flow = refit(flow, 0)                     # ellipse / line / spline (flow_fit's rule)

Every function returns a new :class:`MotionFlow` (the input is not changed); a changed
curve has ``edited=True``; bad input raises :class:`FlowEditError` (one line). Θ per
hop (``MotionFlow.theta``, rad) follows the closed curves' hop counts when an edit
touches a closed hop chain (:func:`hop_theta`).
Pixels are (u, v) px, origin at the centre of the top-left pixel.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .errors import SelfCalibrationError
from .flow import theta_from_hop_counts
from .flow_curves import CURVE_FORMS, FlowCurve, MotionFlow
from .flow_fit import fit_curve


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
    """Θ per hop (rad) from the closed hop chains' hop counts, as the matching computes it
    (:func:`.flow.theta_from_hop_counts`: robust mean of 2π / N); None if there are none."""
    return theta_from_hop_counts([c.hop_count for c in curves if _counts(c)])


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


def refit(flow: MotionFlow, index: int, form: str | None = None) -> MotionFlow:
    """Curve ``index`` re-fitted (:func:`.flow_fit.fit_curve`) by ``form`` (one of
    CURVE_FORMS), or by the fitting rule of its motion's kind when None."""
    c = _curve(flow, index)
    if form is not None and form not in CURVE_FORMS:
        raise FlowEditError(f"unknown curve form {form!r}; known: {', '.join(CURVE_FORMS)}")
    try:
        fit = fit_curve(c.pixels, flow.kind, closed=c.closed, form=form)
    except SelfCalibrationError as e:
        raise FlowEditError(str(e)) from None
    return _replace(flow, index, replace(c, fit=fit, edited=True))
