"""Flow curves as smooth parametric curves: interpolation, crossings, nearest points.

The solvers of docs/algorithms.md §8 intersect flow curves of different motions
("a pixel lying on 2 flow curves") and read the hop parameter at the crossing::

    a = CurveSpline.of(curve)                 # hop index k for hop chains, else chord length
    st = crossings(a, b)                      # (m, 2) parameters (s on a, t on b)
    px = a(st[:, 0])                          # (m, 2) crossing pixels
    s, dist = a.nearest(point)                # closest parameter, signed distance (px)

Interpolation is a quintic B-spline through the curve's pixels (scipy
``make_interp_spline``; lower degree for short curves). A closed hop chain of hop count
N is extended periodically (pixel k is also pixel k ± N), so it interpolates across the
closure. Crossings are found on the polylines (segment tests) and refined by Newton's
method on the splines; nearest points likewise.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline, splprep
from scipy.spatial import cKDTree

from .flow_curves import FlowCurve

_NEWTON_STEPS = 12
#: curves meeting at a smaller angle (sine) do not cross but overlap or touch
MIN_SIN = 0.01
#: px: points of a non-hop curve closer together along it are averaged (:func:`_thinned`)
MIN_SPACING = 1.0
#: px: pixel noise below this is taken as none (an interpolating spline's own error on
#: smooth curves sampled every pixel or two is far below it; FITPACK's smoothing fit
#: needs a noise level well above round-off)
NOISE_FLOOR = 1e-4


@dataclass(frozen=True)
class CurveSpline:
    """A flow curve as a spline C(t) → (u, v) px over t ∈ [lo, hi].

    t: hop index for hop chains (``hops``), else cumulative chord length in px.
    period: the hop count of a closed hop chain (C(t + period) = C(t)), else None.
    step: parameter step of :meth:`polyline` (1/4 hop, or 2 px of chord).
    sigma: std (px) of the curve's offset across itself (:meth:`smoothed`; 0 from
    :meth:`of`, which takes the pixels as exact).
    """

    spline: BSpline
    lo: float
    hi: float
    period: float | None
    step: float
    sigma: float = 0.0

    @classmethod
    def smoothed(cls, curve: FlowCurve) -> "CurveSpline":
        """The spline of a sampled (non-hop, open) flow curve with noisy pixels: a cubic
        smoothing spline (:func:`_smoothing`) for σ̂, the pixel noise (:func:`pixel_noise`);
        ``sigma``, the fitted curve's std: σ̂ √(m / n) for m spline coefficients, or half
        the RMS difference between the fits to the even and to the odd pixels if larger
        (that sees the fit's wander, which the knot count does not). Curves with σ̂ below
        ``NOISE_FLOOR``, hop chains and closed curves are interpolated (:meth:`of`) with
        ``sigma`` = max(σ̂, ``NOISE_FLOOR``)."""
        px = _thinned(np.asarray(curve.pixels, float))
        noise = pixel_noise(px)
        if curve.hops or curve.closed or noise < NOISE_FLOOR or len(px) < 8:
            sp = cls.of(curve)
            return cls(sp.spline, sp.lo, sp.hi, sp.period, sp.step, max(noise, NOISE_FLOOR))
        t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(px, axis=0), axis=1))])
        full, halves = (_smoothing(px[i::j], t[i::j], noise) for i, j in ((0, 1), (0, 2)))
        other = _smoothing(px[1::2], t[1::2], noise)
        tt = t[2:-2]
        half_rms = float(np.sqrt(np.mean(np.sum((halves(tt) - other(tt)) ** 2, axis=1))))
        m = len(full.t) - full.k - 1
        return cls(full, float(t[0]), float(t[-1]), None, 2.0,
                   max(noise * np.sqrt(m / len(px)), half_rms / 2))

    @classmethod
    def of(cls, curve: FlowCurve) -> "CurveSpline":
        """The spline of a flow curve (≥ 2 pixels)."""
        px = np.asarray(curve.pixels, float)
        if curve.hops:
            t = np.arange(len(px), dtype=float)
        else:
            px = _thinned(px)
            t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(px, axis=0), axis=1))])
        period = None
        if curve.closed and curve.hops and curve.hop_count:
            period = float(curve.hop_count)
            n = len(px)
            t = np.concatenate([t - period, t, t + period])
            px = np.concatenate([px, px, px])
            keep = (t >= -min(6, n)) & (t <= period + min(6, n))
            t, px = t[keep], px[keep]
        order = np.argsort(t)
        t, px = t[order], px[order]
        keep = np.concatenate([[True], np.diff(t) > 1e-9])
        t, px = t[keep], px[keep]
        deg = min(5, len(t) - 1)
        deg -= deg % 2 == 0 and deg > 1
        spl = make_interp_spline(t, px, k=deg)
        lo, hi = (0.0, period) if period is not None else (float(t[0]), float(t[-1]))
        return cls(spl, lo, hi, period, 0.25 if curve.hops else 2.0)

    def __call__(self, t) -> np.ndarray:
        return self.spline(np.asarray(t, float))

    def tangent(self, t) -> np.ndarray:
        return self._d1(np.asarray(t, float))

    @cached_property
    def _d1(self) -> BSpline:
        return self.spline.derivative()

    def polyline(self, step: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(parameters (n,), pixels (n, 2)) sampling the curve (a closed one once around
        and a little beyond); ``step`` in parameter units (default: ``self.step``)."""
        span = self.hi - self.lo
        lo, hi = (self.lo - 0.05 * span, self.hi + 0.05 * span) if self.period else (self.lo, self.hi)
        step = self.step if step is None else step
        n = max(int(np.ceil((hi - lo) / step)) + 1, 2)
        t = np.linspace(lo, hi, n)
        return t, self(t)

    @cached_property
    def _segments(self) -> tuple[np.ndarray, np.ndarray, cKDTree, float, np.ndarray]:
        """(parameters, pixels of :meth:`polyline`, KD-tree of its segment midpoints,
        half the longest segment, bounding box (2, 2))."""
        t, px = self.polyline()
        half = float(np.linalg.norm(np.diff(px, axis=0), axis=1).max()) / 2
        return t, px, cKDTree((px[1:] + px[:-1]) / 2), half, np.array([px.min(0), px.max(0)])

    def wrap(self, t: np.ndarray) -> np.ndarray:
        """Parameters folded into [lo, hi) for a closed curve (unchanged otherwise)."""
        t = np.asarray(t, float)
        return t if self.period is None else np.mod(t - self.lo, self.period) + self.lo

    def inside(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, float)
        return np.ones(t.shape, bool) if self.period is not None else (t >= self.lo) & (t <= self.hi)

    def nearest(self, point) -> tuple[float, float]:
        """(parameter of the curve point nearest to ``point`` (2,), signed distance px:
        positive to the left of the curve's direction in (u, v))."""
        p = np.asarray(point, float)
        t, px = self.polyline()
        s = float(t[np.argmin(np.linalg.norm(px - p, axis=1))])
        d2 = self._d1.derivative()
        for _ in range(_NEWTON_STEPS):
            r, g, gg = self(s) - p, self.tangent(s), d2(s)
            den = g @ g + r @ gg
            if den <= 0:
                break
            s = float(np.clip(s - (r @ g) / den, *(t[0], t[-1])))
        r, g = p - self(s), self.tangent(s)
        return s, float(np.sign(g[0] * r[1] - g[1] * r[0]) * np.linalg.norm(r))


def _smoothing(px: np.ndarray, t: np.ndarray, noise: float) -> BSpline:
    """Cubic FITPACK smoothing spline of pixels (n, 2) over parameters t (n,) whose
    residual sum of squares is at the low end of the expected (N ± √(2N)) σ², N = 2n
    (the high end lets the fit stray from the curve as far as the noise)."""
    n2 = 2 * len(px)
    (knots, coef, k), _ = splprep(px.T, u=t, k=3, s=(n2 - np.sqrt(2 * n2)) * noise ** 2)
    return BSpline(knots, np.column_stack(coef), k)


def pixel_noise(px: np.ndarray) -> float:
    """Robust std (px) of the independent noise of a smooth curve's pixels (n, 2) sampled
    densely: from the 4th differences (variance 70 σ² per coordinate; a smooth curve's
    own 4th differences are of order h⁴ / R³ for spacing h and radius of curvature R,
    negligible), their median absolute value / 0.6745. 0 for fewer than 5 pixels."""
    if len(px) < 5:
        return 0.0
    d4 = np.diff(np.asarray(px, float), n=4, axis=0)
    return float(np.median(np.abs(d4)) / 0.6745 / np.sqrt(70.0))


def _thinned(px: np.ndarray) -> np.ndarray:
    """An ordered curve's pixels (n, 2) with each run of points closer together than
    ``MIN_SPACING`` px along it replaced by its middle point (densified curves hold
    near-duplicate matches whose jitter would make an interpolating spline oscillate; a
    kept point is a measured one, so exact curves stay exact)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(px, axis=0), axis=1))])
    _, first, count = np.unique(np.floor(s / MIN_SPACING).astype(int), return_index=True, return_counts=True)
    if len(first) == len(px) or len(first) < 2:
        return px
    return px[first + count // 2]


def _segment_hits(a: CurveSpline, b: CurveSpline) -> np.ndarray:
    """(m, 2) fractional indices (i + a, j + b) where segment i of a's polyline crosses
    segment j of b's."""
    _, pa, tree_a, ra, box_a = a._segments
    _, pb, tree_b, rb, box_b = b._segments
    if (box_a[0] > box_b[1] + 1e-9).any() or (box_b[0] > box_a[1] + 1e-9).any():
        return np.zeros((0, 2))
    near = tree_a.query_ball_tree(tree_b, ra + rb + 1e-9)
    i = np.repeat(np.arange(len(near)), [len(x) for x in near])
    if len(i) == 0:
        return np.zeros((0, 2))
    j = np.concatenate([np.asarray(x, int) for x in near if x])
    da, db = pa[i + 1] - pa[i], pb[j + 1] - pb[j]
    w = pb[j] - pa[i]
    den = da[:, 0] * db[:, 1] - da[:, 1] * db[:, 0]
    ok = np.abs(den) > 1e-300
    a = np.where(ok, (w[:, 0] * db[:, 1] - w[:, 1] * db[:, 0]) / np.where(ok, den, 1), -1)
    b = np.where(ok, (w[:, 0] * da[:, 1] - w[:, 1] * da[:, 0]) / np.where(ok, den, 1), -1)
    hit = ok & (a >= 0) & (a < 1) & (b >= 0) & (b < 1)
    return np.column_stack([i[hit] + a[hit], j[hit] + b[hit]])


def crossings(a: CurveSpline, b: CurveSpline) -> np.ndarray:
    """(m, 2) parameters (s, t) with a(s) = b(t): every crossing of the two curves at an
    angle (sine) above ``MIN_SIN``, refined by Newton's method; a closed curve's
    parameter is folded into one turn."""
    ta, tb = a._segments[0], b._segments[0]
    hits = _segment_hits(a, b)
    if len(hits) == 0:
        return np.zeros((0, 2))
    s = np.interp(hits[:, 0], np.arange(len(ta)), ta)
    t = np.interp(hits[:, 1], np.arange(len(tb)), tb)
    for _ in range(_NEWTON_STEPS):
        r = a(s) - b(t)
        ga, gb = a.tangent(s), -b.tangent(t)
        det = ga[:, 0] * gb[:, 1] - ga[:, 1] * gb[:, 0]
        det = np.where(np.abs(det) > 1e-300, det, 1e-300)
        s = np.clip(s - (r[:, 0] * gb[:, 1] - r[:, 1] * gb[:, 0]) / det, ta[0], ta[-1])
        t = np.clip(t - (ga[:, 0] * r[:, 1] - ga[:, 1] * r[:, 0]) / det, tb[0], tb[-1])
    ga, gb = a.tangent(s), b.tangent(t)
    sin = np.abs(ga[:, 0] * gb[:, 1] - ga[:, 1] * gb[:, 0]) / np.maximum(
        np.linalg.norm(ga, axis=1) * np.linalg.norm(gb, axis=1), 1e-300)
    ok = a.inside(s) & b.inside(t) & (np.linalg.norm(a(s) - b(t), axis=1) < 1e-6) & (sin > MIN_SIN)
    st = np.column_stack([a.wrap(s[ok]), b.wrap(t[ok])])
    return _distinct(st, a, b)


def _distinct(st: np.ndarray, a: CurveSpline, b: CurveSpline) -> np.ndarray:
    """Crossings with duplicates (the overlap of a closed curve's polyline) removed."""
    if len(st) < 2:
        return st
    px = a(st[:, 0])
    keep = np.ones(len(st), bool)
    for i, j in sorted(cKDTree(px).query_pairs(1e-4)):
        if keep[i]:
            keep[j] = False
    return st[keep]
