"""Fitted forms of flow curves: ellipses, lines and smoothing splines (docs/algorithms.md §8).

Synopsis::

    from core.selfcal.flow_fit import fit_curve, fit_ellipse, fit_points
    fit = fit_curve(pixels, "rotation", closed=True)     # CurveFit: form chosen by the rule below
    fit = fit_curve(pixels, "translation", form="spline")
    xy = fit_points(fit, 200)                            # (200, 2) px along the fitted form

Forms (:class:`~core.selfcal.flow_curves.CurveFit`):

* ``ellipse``: OpenCV's ``fitEllipseDirect`` (Fitzgibbon's direct least-squares conic
  fit constrained to an ellipse; exact on points of an ellipse), on the points centred on
  their mean. Rotation flow curves are exact conics for an undistorted pinhole and for
  the unified (central catadioptric) model — a cone about the centre cuts the model's
  viewing sphere in a circle, imaged in perspective from its second centre (circles for
  ξ = 1) — and nearly so for fisheyes and mild distortion.
* ``line``: total least squares (the principal direction of the centred points).
* ``spline``: scipy's ``splprep`` cubic smoothing spline, periodic for closed curves,
  smoothing ``s = n · smooth_px²``.

``rms`` is the RMS distance of the pixels to the form: perpendicular for lines, the
Sampson (first-order geometric) distance for ellipses, the distance to the spline point of
each pixel's parameter for splines.

**Rule** (``form=None``): the simplest adequate form — an ellipse for rotation curves,
a line for translation curves — when its rms is at most ``tol`` px, else a spline
smoothed to at most ``tol`` (``smooth_px = min(smooth_px, tol)``) if it fits better.
Curves that are not conics / lines (fisheye and distorted rotation curves at a tight
``tol``, translation curves of any distorted camera, real catadioptric systems off the
ideal model) fall to splines; ``form`` overrides the rule (the spec's "splines for
catadioptric curves" is then ``form="spline"``).
"""
from __future__ import annotations

import cv2
import numpy as np
from scipy.interpolate import splev, splprep

from .errors import SelfCalibrationError
from .flow_curves import CURVE_FORMS, MOTION_KINDS, CurveFit

SPLINE_DEGREE = 3


def _points(pixels, least: int) -> np.ndarray:
    p = np.asarray(pixels, float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if len(p) < least:
        raise SelfCalibrationError(f"a curve fit needs at least {least} finite pixels, got {len(p)}")
    return p


def fit_ellipse(pixels) -> CurveFit:
    """Ellipse through pixels (n ≥ 5, 2): params (u, v, a, b, angle of a in [0, π))."""
    p = _points(pixels, 5)
    mean = p.mean(axis=0)
    (u, v), (w, h), ang = cv2.fitEllipseDirect((p - mean).astype(np.float32))
    if not (np.isfinite([u, v, w, h, ang]).all() and min(w, h) > 0):
        raise SelfCalibrationError("the ellipse fit failed: the pixels do not outline an ellipse")
    a, b, phi = (w / 2, h / 2, np.radians(ang)) if w >= h else (h / 2, w / 2, np.radians(ang) + np.pi / 2)
    params = np.array([u + mean[0], v + mean[1], a, b, phi % np.pi])
    return CurveFit("ellipse", params, _rms(ellipse_distance(params, p)))


def ellipse_conic(params) -> np.ndarray:
    """(3, 3) symmetric conic matrix C of an ellipse (x^T C x = 0, x = (u, v, 1))."""
    u, v, a, b, phi = params
    c, s = np.cos(phi), np.sin(phi)
    T = np.array([[c, s, -(c * u + s * v)], [-s, c, s * u - c * v], [0, 0, 1]])   # pixel → ellipse frame
    return T.T @ np.diag([1 / a ** 2, 1 / b ** 2, -1.0]) @ T


def ellipse_distance(params, pixels) -> np.ndarray:
    """(n,) Sampson distance, px, of pixels (n, 2) to an ellipse."""
    C = ellipse_conic(params)
    x = np.column_stack([pixels, np.ones(len(pixels))])
    Cx = x @ C
    return np.abs(np.einsum("ij,ij->i", x, Cx)) / (2 * np.linalg.norm(Cx[:, :2], axis=1))


def fit_line(pixels) -> CurveFit:
    """Total-least-squares line through pixels (n ≥ 2, 2): params (u, v, du, dv), unit (du, dv)."""
    p = _points(pixels, 2)
    mean = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - mean, full_matrices=False)
    d = vt[0] if vt[0][np.argmax(np.abs(vt[0]))] > 0 else -vt[0]
    normal = np.array([-d[1], d[0]])
    return CurveFit("line", np.r_[mean, d], _rms((p - mean) @ normal))


def fit_spline(pixels, closed: bool, smooth_px: float = 0.3) -> CurveFit:
    """Cubic smoothing spline through ordered pixels (n ≥ 6, 2); periodic when closed.
    params: (m, 2) control points, knots: (m + 4,) (scipy's tck with degree 3)."""
    p = _points(pixels, 2 * SPLINE_DEGREE)
    keep = np.r_[True, np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9]
    p = p[keep]
    if closed:
        p = np.vstack([p, p[:1]])
    if len(p) <= SPLINE_DEGREE + 1:
        raise SelfCalibrationError(f"a spline fit needs more distinct pixels, got {len(p)}")
    (knots, coef, _), u = splprep([p[:, 0], p[:, 1]], s=len(p) * smooth_px ** 2, k=SPLINE_DEGREE,
                                  per=int(closed), quiet=2)
    on = np.column_stack(splev(u, (knots, coef, SPLINE_DEGREE)))
    return CurveFit("spline", np.column_stack(coef), _rms(np.linalg.norm(on - p, axis=1)), knots=knots)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(e))))


def fit_curve(pixels, kind: str, closed: bool = False, form: str | None = None, tol: float = 0.5,
              smooth_px: float = 0.3) -> CurveFit:
    """The fitted form of a flow curve (pixels (n, 2), ordered) of a motion of ``kind``
    ("rotation" / "translation"), by the module's rule unless ``form`` is given."""
    if kind not in MOTION_KINDS:
        raise SelfCalibrationError(f"unknown motion kind {kind!r}; known: {', '.join(MOTION_KINDS)}")
    if form is not None:
        if form not in CURVE_FORMS:
            raise SelfCalibrationError(f"unknown curve form {form!r}; known: {', '.join(CURVE_FORMS)}")
        return _FITS[form](pixels, closed, smooth_px)
    simple = fit_ellipse(pixels) if kind == "rotation" else fit_line(pixels)
    if simple.rms <= tol:
        return simple
    spline = fit_spline(pixels, closed, min(smooth_px, tol))
    return spline if spline.rms < simple.rms else simple


_FITS = {"ellipse": lambda p, closed, s: fit_ellipse(p), "line": lambda p, closed, s: fit_line(p),
         "spline": fit_spline}


def fit_points(fit: CurveFit, n: int = 200, extent: float = 100.0) -> np.ndarray:
    """(n, 2) pixels along a fitted form: once around an ellipse, along a spline's
    parameter, or ``extent`` px either side of a line's point."""
    s = np.linspace(0.0, 1.0, int(n))
    if fit.form == "ellipse":
        u, v, a, b, phi = fit.params
        t = 2 * np.pi * s
        c, si = np.cos(phi), np.sin(phi)
        return np.column_stack([u + a * np.cos(t) * c - b * np.sin(t) * si,
                                v + a * np.cos(t) * si + b * np.sin(t) * c])
    if fit.form == "line":
        return fit.params[:2] + np.outer((2 * s - 1) * extent, fit.params[2:4])
    return np.column_stack(splev(s, (fit.knots, list(fit.params.T), SPLINE_DEGREE)))
