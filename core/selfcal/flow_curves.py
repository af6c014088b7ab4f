"""Flow curves: the data that generic self-calibration works on (docs/algorithms.md §8).

A flow curve of one motion is the set of pixels that see one scene point at some
time during that motion. Under a pure rotation its rays lie on a right circular cone
about the rotation axis; under a pure translation they lie in one plane with the
motion direction. The matching (:mod:`.matching`), the hop chains and curve fits
(:mod:`.flow`), the user's edits (the GUI) and the solvers all exchange these two
frozen dataclasses::

    curve = FlowCurve(pixels=np.array([[u0, v0], [u1, v1], ...]), motion="rot1")
    rot1 = MotionFlow(name="rot1", kind="rotation", curves=(curve, ...), centre=(u, v))

Pixels follow the project convention: (u, v), origin at the centre of the top-left
pixel, u right, v down.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import SelfCalibrationError

MOTION_KINDS = ("rotation", "translation")
CURVE_FORMS = ("ellipse", "spline", "line")


@dataclass(frozen=True)
class CurveFit:
    """A fitted form of a flow curve.

    form: ``"ellipse"`` (params: centre u, v, semi-axes a ≥ b, angle of a in rad,
    all pixels / rad), ``"line"`` (params: a point (u, v) and a unit direction) or
    ``"spline"`` (params: (m, 2) control points of a periodic or open smoothing spline,
    in pixels). rms: distance of the curve's pixels to the fitted form, pixels.
    knots: a spline's knot vector (m + 4,) (cubic; scipy's ``tck = (knots,
    [params[:, 0], params[:, 1]], 3)``, parameter in [0, 1]); None for the other forms.
    """

    form: str
    params: np.ndarray
    rms: float
    knots: np.ndarray | None = None

    def __post_init__(self):
        if self.form not in CURVE_FORMS:
            raise SelfCalibrationError(f"unknown curve form {self.form!r}; known: {', '.join(CURVE_FORMS)}")
        p = np.asarray(self.params, float)
        size = {"ellipse": 5, "line": 4}.get(self.form)
        ok = p.size == size if size else (p.ndim == 2 and p.shape[1] == 2 and self.knots is not None)
        if not ok or not np.isfinite(p).all():
            raise SelfCalibrationError(f"{self.form} fit parameters have the wrong shape {p.shape} or are "
                                       "not finite (a spline needs (m, 2) control points and knots)")
        object.__setattr__(self, "params", p if self.form == "spline" else p.ravel())
        if self.knots is not None:
            object.__setattr__(self, "knots", np.asarray(self.knots, float))


@dataclass(frozen=True)
class FlowCurve:
    """One flow curve.

    pixels: (n, 2) float, ordered along the curve.
    motion: name of the :class:`MotionFlow` it belongs to.
    hops: consecutive pixels are exactly one motion step apart (a hop chain p → p′ → p″);
        False when the pixels only sample the curve (fused frames, interpolation, a
        redrawn curve).
    closed: the curve closes on itself (a rotation whose axis pierces the image).
    hop_count: for a closed hop chain, the number of hops once around, with the last
        hop interpolated (fractional); None otherwise. Θ = 2π / hop_count.
    fit: the fitted form, or None.
    edited: the user changed this curve (kept through re-fits).
    """

    pixels: np.ndarray
    motion: str
    hops: bool = True
    closed: bool = False
    hop_count: float | None = None
    fit: CurveFit | None = None
    edited: bool = False

    def __post_init__(self):
        p = np.asarray(self.pixels, float)
        if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.isfinite(p).all():
            raise SelfCalibrationError(f"a flow curve needs (n ≥ 2, 2) finite pixels, got shape {p.shape}")
        object.__setattr__(self, "pixels", p)
        if self.hop_count is not None and not (np.isfinite(self.hop_count) and self.hop_count > 1):
            raise SelfCalibrationError(f"a hop count must be a finite number > 1, got {self.hop_count}")


@dataclass(frozen=True)
class MotionFlow:
    """The flow curves of one motion (one image sequence of one rotation or translation).

    kind: ``"rotation"`` (about an axis through the optical centre) or ``"translation"``.
    centre: (2,) pixel where the rotation axis pierces the image (the centre pixel p of
        the rotation), or the translation's focus of expansion; None when outside the
        image or unknown.
    theta: rotation angle per hop in radians (from the closed curves' hop counts), or
        None (unknown, or a translation).
    tracing: a translation's checked flows of its largest frame step (a
        :class:`.flow.StepFlow`, what :mod:`.flow_traced` traces curves through), or None
        (curves only: simulated, read from a session, a rotation); not compared.
    """

    name: str
    kind: str
    curves: tuple[FlowCurve, ...]
    centre: np.ndarray | None = None
    theta: float | None = None
    tracing: object = field(default=None, compare=False, repr=False)

    def __post_init__(self):
        if self.kind not in MOTION_KINDS:
            raise SelfCalibrationError(f"unknown motion kind {self.kind!r}; known: {', '.join(MOTION_KINDS)}")
        object.__setattr__(self, "curves", tuple(self.curves))
        if self.centre is not None:
            c = np.asarray(self.centre, float).ravel()
            if c.shape != (2,) or not np.isfinite(c).all():
                raise SelfCalibrationError(f"a motion's centre pixel must be 2 finite numbers, got {self.centre!r}")
            object.__setattr__(self, "centre", c)
        if self.theta is not None and not (np.isfinite(self.theta) and 0 < self.theta <= np.pi):
            raise SelfCalibrationError(f"a rotation angle per hop must be in (0, π] rad, got {self.theta}")
