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

from dataclasses import dataclass

import numpy as np

MOTION_KINDS = ("rotation", "translation")
CURVE_FORMS = ("ellipse", "spline", "line")


@dataclass(frozen=True)
class CurveFit:
    """A fitted form of a flow curve.

    form: ``"ellipse"`` (params: centre u, v, semi-axes a ≥ b, angle of a in rad,
    all pixels / rad), ``"line"`` (params: a point (u, v) and a unit direction) or
    ``"spline"`` (params: (m, 2) control points of a periodic or open smoothing spline,
    in pixels). rms: distance of the curve's pixels to the fitted form, pixels.
    """

    form: str
    params: np.ndarray
    rms: float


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


@dataclass(frozen=True)
class MotionFlow:
    """The flow curves of one motion (one image sequence of one rotation or translation).

    kind: ``"rotation"`` (about an axis through the optical centre) or ``"translation"``.
    centre: (2,) pixel where the rotation axis pierces the image (the centre pixel p of
        the rotation), or the translation's focus of expansion; None when outside the
        image or unknown.
    theta: rotation angle per hop in radians (from the closed curves' hop counts), or
        None (unknown, or a translation).
    """

    name: str
    kind: str
    curves: tuple[FlowCurve, ...]
    centre: np.ndarray | None = None
    theta: float | None = None
