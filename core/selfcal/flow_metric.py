"""Two rotations + one translation → metric rays (docs/algorithms.md §8, §9.5.2 of the
thesis): the practical algorithm of generic self-calibration of a central camera.

    res = solve_metric(rot1, rot2, [trans])          # MotionFlow's
    res.pixels, res.directions                       # (N, 2) px, (N, 3) unit, frame below
    res.alpha, res.theta1, res.theta2, res.h, res.d  # rad, rad, rad, π₁ units

Steps (:mod:`.flow_plane` does 1–3): (1) rotation 1's hop chains are concentric circles
on π₁ (z = h, orthogonal to axis 1), angle Θ₁ per hop; (2) their radii and offset angles
from the chords the translational curves (straight lines on π₁) cut on them; (3) d, the
π₁ radius at p₂, the centre pixel of rotation 2; (4) the rotation-2 curve through p₁ is
an ellipse on π₁ with major semi-axis r_a, and tan²α = 1 − d/r_a, h = d / tan α
(the corrected relation; the thesis's printed one has a spurious factor 2), then h is
refined so that every rotation-2 curve's crossings with the circles lie on one cone about
axis 2 (1-D bounded search about the ellipse's h of the median within-curve spread,
curves spread far more than the others rejected: far less sensitive to noise; over
α ∈ 0.5°–70° when no rotation-2 curve passes through p₁ or its ellipse is inconsistent
with d, warned); (5) every
rotation-1 pixel's ray is the direction to (r cos φ, r sin φ, h); beyond the rotation-1
curves (:mod:`.flow_outside`), a rotation-2 hop pixel lies on its axis-2 cone, Θ₂ per hop
from its chain's crossings with the circles, and where a rotation-2 chain crosses a
translational curve the ray is the intersection of that curve's line at infinity with
the chain's axis-2 cone. Open hop chains are first cut to less than one turn
(:func:`one_turn`).

Frame: the optical centre at the origin, z along axis 1, x, y following the image axes
u, v around p₁ (a right-handed camera-like frame); the rays are determined up to a
rotation about z, i.e. up to a global rotation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.spatial import Delaunay

from ..geometry import unit
from .errors import SelfCalibrationError
from .flow_crossings import CurveSpline
from .flow_curves import MotionFlow
from .flow_outside import axis2_chains, cone_line_rays, hop_rays
from .flow_plane import Circles, fit_circles, image_sense, locate, on_circles, rays

#: farthest (px) the rotation-2 curve used for the ellipse may pass from p₁
THROUGH_TOL_PX = 2.0
#: rotation-2 curves spread more than this many robust σ about their cone are rejected, for up to this many rounds
CONE_REJECT, CONE_ROUNDS = 3.0, 4


@dataclass(frozen=True)
class MetricFlowResult:
    """Rays of the metric algorithm. pixels (N, 2), directions (N, 3) unit (frame: module
    docstring); alpha: angle between the axes, theta1, theta2: rotation per hop (rad);
    h, d: π₁ distance and inter-axis distance (units of the reference circle's radius);
    residuals: per step; warnings: reasons the result may be poor."""

    pixels: np.ndarray
    directions: np.ndarray
    alpha: float
    theta1: float
    theta2: float | None
    h: float
    d: float
    residuals: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


def alpha_h_from_ellipse(r_a: float, d: float) -> tuple[float, float]:
    """(α rad, h) from the major semi-axis r_a of the rotation-2 ellipse through axis 1 and
    the inter-axis distance d on π₁: 2 r_a = h tan 2α and d = h tan α give
    tan²α = 1 − d / r_a, h = d / tan α."""
    t2 = 1.0 - d / r_a
    if not (r_a > 0 and d > 0 and t2 > 0):
        raise SelfCalibrationError(f"the rotation-2 ellipse (semi-axis {r_a:.4g}) is inconsistent "
                                   f"with the inter-axis distance {d:.4g} on π₁")
    ta = math.sqrt(t2)
    return math.atan(ta), d / ta


def fit_ellipse(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Algebraic conic fit (SVD null vector) of π₁ points (m ≥ 5, 2): (centre (2,),
    semi-axes (2,) major first, RMS of the algebraic distance over the gradient ≈ the
    geometric residual). SelfCalibrationError unless an ellipse."""
    s = float(np.sqrt(np.mean(np.sum(points ** 2, axis=1)))) or 1.0
    x, y = (points / s).T
    M = np.column_stack([x * x, x * y, y * y, x, y, np.ones_like(x)])
    a, b, c, d, e, f = np.linalg.svd(M)[2][-1]
    A = np.array([[a, b / 2], [b / 2, c]])
    g = np.array([d, e]) / 2
    if np.linalg.det(A) <= 1e-12:
        raise SelfCalibrationError("the rotation-2 flow curve through p₁ is not an ellipse on π₁ "
                                   "(inter-axis angle ≥ 45°?)")
    centre = -np.linalg.solve(A, g)
    k = g @ np.linalg.solve(A, g) - f
    lam = np.linalg.eigvalsh(A)
    axes = np.sqrt(k / lam)
    if not np.isfinite(axes).all():
        raise SelfCalibrationError("the rotation-2 flow curve through p₁ is not an ellipse on π₁")
    grad = np.column_stack([2 * a * x + b * y + d, b * x + 2 * c * y + e])
    res = (M @ np.array([a, b, c, d, e, f])) / np.maximum(np.linalg.norm(grad, axis=1), 1e-300)
    return centre * s, np.sort(axes)[::-1] * s, float(np.sqrt(np.mean(res ** 2)) * s)


def _cone_angles(groups: list[np.ndarray], h: float, d: float, phi2: float) -> list[np.ndarray]:
    """Angles (rad) to axis 2 of each group of π₁ points (m, 2) for π₁ distance h."""
    a2 = unit(np.array([d * math.cos(phi2), d * math.sin(phi2), h]))
    return [np.arctan2(np.linalg.norm(np.cross(rays(p, h), a2), axis=1), rays(p, h) @ a2) for p in groups]


def _search_h(groups: list[np.ndarray], d: float, phi2: float, lo: float, hi: float) -> float:
    """h in [lo, hi] minimising the median over curves of the variance of their angles to
    axis 2 (robust to a few drifted curves) relative to the variance over all curves (else
    h → ∞ would shrink every angle): the best of 48 log-spaced values, then a bounded search."""
    def cost(h):
        g = _cone_angles(groups, h, d, phi2)
        return float(np.median([np.var(x) for x in g]) / max(np.var(np.concatenate(g)), 1e-300))

    grid = np.geomspace(lo, hi, 48)
    k = int(np.argmin([cost(h) for h in grid]))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    return float(minimize_scalar(cost, bounds=(a, b), method="bounded",
                                 options={"xatol": 1e-13 * b}).x)


def refine_h(circ: Circles, rot2: MotionFlow, d: float, phi2: float, lo: float, hi: float) -> float:
    """h in [lo, hi] such that every rotation-2 curve's crossings with the circles lie on
    one cone about axis 2 (:func:`_search_h`), robustly: curves whose spread of angles is
    more than ``CONE_REJECT`` robust σ above the curves' median spread (drifted chains,
    wrong crossings) are dropped and h searched again, up to ``CONE_ROUNDS`` times."""
    groups = [p for c in rot2.curves if len(c.pixels) >= 4
              for p in [on_circles(circ, CurveSpline.of(c))[1]] if len(p) >= 3]
    if not groups:
        raise SelfCalibrationError("no rotation-2 flow curve crosses the rotation-1 circles 3 times")
    h = _search_h(groups, d, phi2, lo, hi)
    for _ in range(CONE_ROUNDS):
        spread = np.array([np.std(x) for x in _cone_angles(groups, h, d, phi2)])
        med = np.median(spread)
        keep = spread <= med + CONE_REJECT * 1.4826 * np.median(np.abs(spread - med)) + 1e-12
        if keep.all():
            break
        groups = [p for p, k in zip(groups, keep) if k]
        h = _search_h(groups, d, phi2, lo, hi)
    return h


def _theta(flow: MotionFlow) -> float | None:
    """Θ of a rotation: its own, else the mean of 2π / hop count of the closed chains."""
    if flow.theta is not None:
        return float(flow.theta)
    n = [c.hop_count for c in flow.curves if c.closed and c.hop_count]
    return float(np.mean(2 * np.pi / np.asarray(n))) if n else None


def one_turn(flow: MotionFlow) -> MotionFlow:
    """The rotation with every open hop chain cut to its middle part spanning less than
    one turn (n pixels, (n − 1) Θ < 2π). A chain that missed its closure and ran on (both
    ways from its start, up to 1.25 turns each) overlaps itself: hop k and hop k + N are
    one point of its circle, so a line crossing the two layers there gives a false chord
    of nearly zero angle, and a rotation-2 chain's long runs add up Θ's error. Unchanged
    when Θ is unknown."""
    theta = _theta(flow)
    if theta is None:
        return flow
    n_max = int(math.ceil(2 * math.pi / theta))
    curves = []
    for c in flow.curves:
        if c.hops and not c.closed and len(c.pixels) > n_max:
            lo = (len(c.pixels) - n_max) // 2
            c = replace(c, pixels=c.pixels[lo:lo + n_max], fit=None)
        curves.append(c)
    return replace(flow, curves=tuple(curves))


def _rotation1(rot1: MotionFlow, lines: list[CurveSpline]) -> tuple[Circles, list[int]]:
    """Steps 1–2: (circles of rotation 1's hop chains, indices of those chains)."""
    idx = [i for i, c in enumerate(rot1.curves) if c.hops and len(c.pixels) >= 3]
    closed = [rot1.curves[i] for i in idx if rot1.curves[i].closed]
    theta = _theta(rot1)
    if not closed or theta is None:
        raise SelfCalibrationError("rotation 1 has no closed flow curve: Θ₁ is unknown")
    inner = min(closed, key=lambda c: np.linalg.norm(c.pixels - rot1.centre, axis=1).mean())
    splines = [CurveSpline.of(rot1.curves[i]) for i in idx]
    return fit_circles(splines, lines, theta, image_sense(inner.pixels)), idx


def _through_p1(rot2: MotionFlow, p1: np.ndarray) -> tuple[CurveSpline | None, float]:
    """(the rotation-2 curve passing nearest to p₁ or None when none passes within
    ``THROUGH_TOL_PX``, its distance px)."""
    best = (None, math.inf)
    for c in rot2.curves:
        if len(c.pixels) < 4:
            continue
        sp = CurveSpline.of(c)
        k, dist = sp.nearest(p1)
        if (sp.period is not None or sp.lo < k < sp.hi) and abs(dist) < best[1]:
            best = (sp, abs(dist))
    return best if best[1] <= THROUGH_TOL_PX else (None, best[1])


def _ellipse_h(circ: Circles, sp: CurveSpline, d: float) -> tuple[float, float, float]:
    """Step 4: (α, h, ellipse RMS) from the rotation-2 curve through p₁."""
    _, pts = on_circles(circ, sp)
    if len(pts) < 5:
        raise SelfCalibrationError(f"the rotation-2 flow curve through p₁ crosses the rotation-1 "
                                   f"circles only {len(pts)} times (5 needed for its ellipse)")
    _, axes, rms = fit_ellipse(np.vstack([pts, np.zeros((1, 2))]))
    return (*alpha_h_from_ellipse(float(axes[0]), d), rms)


def _alpha_h(circ: Circles, rot2: MotionFlow, p1, p2) -> tuple[float, float, float, float, dict, list]:
    """Steps 3–4: (α, h, d, φ₂, residuals, warnings). Without a usable ellipse (no
    rotation-2 curve through p₁, or one inconsistent with d) h comes from the axis-2 cones
    alone, searched for α in 0.5°–70° (warned)."""
    q2 = locate(circ, p2, p1)
    d, phi2 = float(np.hypot(*q2)), float(math.atan2(q2[1], q2[0]))
    sp, gap = _through_p1(rot2, p1)
    warn = [] if gap < 0.1 else [f"the rotation-2 flow curve nearest to p₁ passes {gap:.2f} px away"]
    alpha0, rms = math.nan, math.nan
    try:
        if sp is None:
            raise SelfCalibrationError("no rotation-2 flow curve passes through p₁")
        alpha0, h0, rms = _ellipse_h(circ, sp, d)
        lo, hi = h0 / 2, 2 * h0
    except SelfCalibrationError as e:
        warn.append(f"{e}: h from the axis-2 cones alone")
        lo, hi = d / math.tan(math.radians(70)), d / math.tan(math.radians(0.5))
    h = refine_h(circ, rot2, d, phi2, lo, hi)
    return math.atan(d / h), h, d, phi2, {"ellipse_rms": rms, "through_p1_px": gap,
                                          "alpha_ellipse_rad": alpha0}, warn


def solve_metric(rot1: MotionFlow, rot2: MotionFlow, translations: Sequence[MotionFlow],
                 rep=None) -> MetricFlowResult:
    """The metric rays from rotation 1 (≥ 1 closed hop chain, centre pixel p₁), rotation 2
    (centre pixel p₂ inside rotation 1's curves, best a flow curve through p₁) and the
    translational curves (any number of translations). rep: a core.jobs.Reporter or None.
    SelfCalibrationError (one line) when a step cannot proceed."""
    lines = [CurveSpline.of(c) for t in translations for c in t.curves if len(c.pixels) >= 3]
    rot1, rot2 = one_turn(rot1), one_turn(rot2)
    circ, idx = _rotation1(rot1, lines)
    if rep is not None:
        rep.step("rotation 1: circles, radii and offsets")
    p1, p2 = np.asarray(rot1.centre, float), np.asarray(rot2.centre, float)
    alpha, h, d, phi2, res, warn = _alpha_h(circ, rot2, p1, p2)
    if rep is not None:
        rep.step("α and h from the rotation-2 ellipse")
    px, dirs = [p1[None]], [np.array([[0.0, 0.0, 1.0]])]
    for i in circ.known:
        pix = np.asarray(rot1.curves[idx[i]].pixels, float)
        px.append(pix)
        dirs.append(rays(circ.point(i, np.arange(len(pix))), h))
    hull = Delaunay(np.vstack(px))
    a2 = unit(np.array([d * math.cos(phi2), d * math.sin(phi2), h]))
    chains, step2 = axis2_chains(circ, rot2, a2, h, _theta(rot2))
    if step2 is not None:
        hp, hd, spread = hop_rays(chains, a2, step2, hull)
        res["axis2_spread_rad"] = float(np.sqrt(np.mean(spread ** 2))) if len(spread) else 0.0
        cp, cd = cone_line_rays(chains, circ, lines, a2, h, step2, hull,
                                max(3 * res["axis2_spread_rad"], 1e-6))
        px += [hp, cp]
        dirs += [hd, cd]
    else:
        warn.append("no rotation-2 chain crosses the rotation-1 circles twice: no rays beyond them")
    if rep is not None:
        rep.step("rays outside the rotation-1 curves")
    res.update({"radii_log_rms": circ.chord_rms[0], "offsets_rms_rad": circ.chord_rms[1],
                "theta1_spread_rad": _theta_spread(rot1)})
    px, dirs = np.vstack(px), np.vstack(dirs)
    ok = np.isfinite(px).all(axis=1) & np.isfinite(dirs).all(axis=1)
    return MetricFlowResult(px[ok], dirs[ok], alpha,
                            circ.theta, None if step2 is None else abs(step2), h, d, res,
                            tuple(warn))


def _theta_spread(rot: MotionFlow) -> float:
    n = [c.hop_count for c in rot.curves if c.closed and c.hop_count]
    return float(np.std(2 * np.pi / np.asarray(n))) if len(n) > 1 else 0.0
