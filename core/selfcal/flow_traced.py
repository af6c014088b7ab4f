"""The affine calibration from exactly 4 translations on flow curves traced in the images
(docs/algorithms.md §8): the curves the construction of :mod:`.flow_affine` needs,
traced through requested pixels from each translation's checked DIS flows.

    res = calibrate_translations([frames1, frames2, frames3, frames4])   # AffineFlowResult
    res = traced_affine(mfs, flows)      # the same from MotionFlow's (FOEs) and step flows

Curves traced from a grid of start pixels do not pass through the points the growth
needs (a point is known where two known lines cross, and a third curve passes there only
by chance), so this module traces them, as :func:`core.sim.flow_truth.affine_flows` draws
them from the truth (:func:`construct`):

1. the sides: the curve of translation a through the FOE F_b, for all a ≠ b (each side
   F_a F_b is traced twice, once by each translation's flow);
2. the cycles (step 3 of :mod:`.flow_affine`): P sampled along the side L₁ = F_i F_j
   (both tracings joined through F_i, :func:`whole_side`), followed along translation k's
   curve to L₂ = F_i F_l, translation j's to L₃ = F_i F_k and translation l's back to L₁
   in P′; the closure P′ = P (other than at F_i) is the root of P′ − P along L₁,
   bracketed by samples of opposite sign and refined by regula falsi; it is kept when it
   closes within the tracing error and P, Q, R lie where every flow is usable;
3. ``passes`` rounds (default 0): the curve of every translation through every new
   point, then up to ``max_points`` crossings of those curves as the next round's points;
4. every crossing of two traced curves of different translations at a sine ≥
   ``MIN_CROSSING_SINE``, where every flow is usable, is a point on both.

The points' curves are known from the construction (a curve traced through a point, the
two curves of a crossing, an FOE on all its translation's curves), so no χ² merge of
crossings decides them; steps 2–4 of :mod:`.flow_affine` run on them
(:func:`.flow_affine.solve_points`).

Tracing: a pixel's curve is its backward chain (reversed) and forward chain through the
flow of the largest frame step K (:func:`.flow.hop_chains`; a hop p → p + F_K(p) stays on
p's flow curve whatever the depth, and K-fold hops accumulate the flow's error over K
times fewer hops: on a 320×240 fisheye the sides' median off-plane error fell from 0.5°
with F₁ to 0.28° with F₄). A chain stops where its hops shrink near its FOE; a curve
through a requested pixel is continued beyond its FOE from a parabola fitted to its
pixels near it (:func:`_beyond`), so that it is the whole line (both halves of the
plane's great circle: a cycle's Q or R may lie on the half beyond the FOE).

FOEs: the fixed point of a translation's measured one-step flow is 0.2–1.3 px off on
rendered 320×240 fisheyes (DIS's flow is least accurate where it vanishes), and every
side is traced through it, so :func:`refine_foe` moves it to where the translation's own
curves, traced from pixels around it through the largest-step flow, meet (worst of 4 FOEs
1.31 / 1.00 / 0.91 → 0.41 / 0.78 / 0.51 px on seeds 0 / 1 / 2).

Noise: a traced curve's error is smooth (the flow's bias, the chain's drift) and zero at
its start pixel, which the pixel noise of its 4th differences does not see (~0.005 px
against ~0.25 px). The two tracings of each side are two independent measurements of one
curve: their RMS distance over their common part, / √2, is the tracing error
(:func:`_side_drift`); every curve's std across itself is at least that, and every
point's pixel std is that.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from .errors import SelfCalibrationError
from .flow import MIN_HOP_TRANSLATION, MIN_PIXELS, StepFlow, foe_starts, hop_chains, motion_flow, step_flows
from .flow_centre import flow_fixed_point
from .flow_advice import cycle_advice
from .flow_affine import CHI2_1, MIN_CROSSING_SINE, AffineFlowResult, solve_points
from .flow_crossings import NOISE_FLOOR, CurveSpline, crossings, pixel_noise
from .flow_curves import FlowCurve, MotionFlow
from .matching import flow_at

#: P samples along L₁ at 1, GROWTH, GROWTH², … px from F_i on either side (the closure is
#: interpolated between two samples: their spacing, 10 % of the distance, bounds its error
#: where the loop map is smooth)
GROWTH = 1.1
#: regula falsi steps refining a closure between its two samples (each traces one loop)
SECANT_STEPS = 3
#: px: pitch of the start pixels around an FOE refined by :func:`refine_foe` (2 × π min(H, W)
#: / (4 pitch) curves through it: 32 on a 320×240 image)
FOE_PITCH = 12.0
#: a curve's pixels used to refine an FOE lie within this many times its start radius:
#: nearer than the start, where a traced curve has drifted least (the FOE errors grew with
#: the radius used: worst of 4 on a 320×240 fisheye 0.41 / 0.46 / 0.49 / 0.69 px within
#: 10 / 16 / 24 / 32 px, start radii 9–14 px)
FOE_NEAR = 0.75


def _beyond(chain: np.ndarray, foe: np.ndarray) -> np.ndarray:
    """A pixel (2,) on the continuation through ``foe`` (2,) of a chain that runs into it
    (its pixels (n, 2) end near it): the chain's last pixels within 4× its end's distance
    r of the FOE, as offsets w(u) = a + b u + c u² from the line along their mean direction
    T (u along T), extrapolated to u = −2r (where the flow is twice as long as at the
    chain's end); NaN if the chain ends further from the FOE than it starts or
    has fewer than 5 such pixels."""
    d = chain - foe
    r = float(np.linalg.norm(d[-1]))
    if r >= np.linalg.norm(d[0]):
        return np.full(2, np.nan)                   # the chain does not run into the FOE
    near = d[np.linalg.norm(d, axis=1) <= 4 * max(r, 1.0)]
    if len(near) < 5:
        return np.full(2, np.nan)
    t = near.mean(axis=0)
    t /= np.linalg.norm(t)
    n = np.array([-t[1], t[0]])
    c = np.polyfit(near @ t, near @ n, 2)
    u = -2 * max(r, 1.0)
    return foe + u * t + np.polyval(c, u) * n


def trace(flows: Sequence[StepFlow], pixels: np.ndarray, name: str, foe: np.ndarray | None = None
          ) -> list[FlowCurve | None]:
    """The translational flow curve through each pixel (M, 2): its backward chain (reversed)
    and forward chain through the flow of the largest step (module docstring), and with
    the translation's FOE ``foe`` (2,) given, the chain from the curve's continuation
    beyond it (:func:`_beyond`) before them (the whole line: both halves of the plane's
    great circle); None where it has fewer than ``MIN_PIXELS`` pixels."""
    pixels = np.asarray(pixels, float).reshape(-1, 2)
    if not len(pixels):
        return []
    f = flows[-1]
    fwd = hop_chains(pixels, [f.forward], fuse=False, min_hop=MIN_HOP_TRANSLATION)
    bwd = hop_chains(pixels, [f.backward], fuse=False, min_hop=MIN_HOP_TRANSLATION)
    if foe is None:
        more = [np.zeros((0, 2))] * len(pixels)
    else:
        starts = np.array([_beyond(b.pixels, foe) for b in bwd])
        more = [c.pixels[::-1] if len(c.pixels) > 1 else np.zeros((0, 2))
                for c in hop_chains(starts, [f.forward], fuse=False, min_hop=MIN_HOP_TRANSLATION)]
    out: list[FlowCurve | None] = []
    for a, b, m in zip(fwd, bwd, more):
        px = np.vstack([m, b.pixels[:0:-1], a.pixels])
        ok = len(px) >= MIN_PIXELS and np.isfinite(px).all()
        out.append(FlowCurve(px, name, hops=False) if ok else None)
    return out


def refine_foe(flows: Sequence[StepFlow], foe: np.ndarray, name: str, iters: int = 3) -> np.ndarray:
    """The FOE (2,) px of a translation refined from its curves (module docstring, FOE):
    from ``foe`` (2,), the curves traced through the pairs of pixels FOE ± r u of
    :func:`.flow.foe_starts` (pitch ``FOE_PITCH``) meet there. Each pair's pixels within
    ``FOE_NEAR`` r of the FOE, as offsets w(u) = a + b u + c u² from the line along their
    principal direction t (normal n), put the FOE F on the curve: (n − b t)·(F − F₀) = a to
    first order; F is the least-squares solution, ``iters`` times. ``foe`` is kept when
    fewer than 3 pairs fit, the system is ill-conditioned, or F moves farther than the
    smallest r."""
    c = np.asarray(foe, float)
    for _ in range(int(iters)):
        starts = foe_starts(c, flows[-1].forward, FOE_PITCH)
        n = len(starts) // 2
        curves = trace(flows, starts, name)
        rows, rhs, radii = [], [], []
        for r, a, b in zip(np.linalg.norm(starts[:n] - c, axis=1), curves[:n], curves[n:]):
            if a is None or b is None:
                continue
            px = np.vstack([a.pixels, b.pixels]) - c
            px = px[np.linalg.norm(px, axis=1) <= FOE_NEAR * r]
            if len(px) < MIN_PIXELS + 2:
                continue
            t = np.linalg.svd(px - px.mean(axis=0))[2][0]
            nrm = np.array([-t[1], t[0]])
            _, b1, a0 = np.polyfit(px @ t, px @ nrm, 2)
            rows.append(nrm - b1 * t)
            rhs.append(a0)
            radii.append(r)
        A = np.asarray(rows).reshape(-1, 2)
        if len(A) < 3 or np.linalg.cond(A) > 1e3:
            return np.asarray(foe, float)
        c = c + np.linalg.lstsq(A, np.asarray(rhs), rcond=None)[0]
        if np.linalg.norm(c - foe) > min(radii):
            return np.asarray(foe, float)
    return c


def _meet(a: FlowCurve | None, b: CurveSpline) -> np.ndarray | None:
    """The crossing pixel (2,) of curve a with curve b (the first if several), or None."""
    if a is None:
        return None
    sa = CurveSpline.of(a)
    st = crossings(sa, b)
    return sa(st[0, 0]) if len(st) else None


def _loop(flows, names, foes, sides: list[CurveSpline], p: np.ndarray) -> tuple[np.ndarray, list, np.ndarray]:
    """(P′ (M, 2) or NaN, the traced curves [through P, Q, R] per sample, the pixels P, Q, R
    (M, 3, 2)) of the loop from samples p (M, 2) on L₁: along flows[0]'s curves to
    sides[1], flows[1]'s to sides[2], flows[2]'s back to sides[0]."""
    curves: list[list] = [[] for _ in p]
    pts = np.full((len(p), 4, 2), np.nan)
    pts[:, 0] = p
    alive = np.ones(len(p), bool)
    for step in range(3):
        idx = np.flatnonzero(alive)
        for i, c in zip(idx, trace(flows[step], pts[idx, step], names[step], foes[step])):
            x = _meet(c, sides[(step + 1) % 3])
            curves[i].append(c)
            if x is None:
                alive[i] = False
            else:
                pts[i, step + 1] = x
    return pts[:, 3], curves, pts[:, :3]


def whole_side(ci: FlowCurve | None, cj: FlowCurve | None, fi: np.ndarray) -> FlowCurve | None:
    """The side F_i F_j as one curve through F_i from its two tracings: ci, translation i's
    curve through F_j (it starts where its chain stopped short of F_i), and cj,
    translation j's through F_i (it passes F_i): cj beyond F_i, then ci; the one given if
    the other is None."""
    if ci is None or cj is None:
        return ci if cj is None else cj
    k = int(np.argmin(np.linalg.norm(cj.pixels - fi, axis=1)))
    return FlowCurve(np.vstack([cj.pixels[k:][::-1], ci.pixels]), ci.motion, hops=False)


def closing_triangle(flows, names, foes, sides: list[FlowCurve], foe: np.ndarray, flows_all, tol: float
                     ) -> tuple[list[FlowCurve], np.ndarray] | None:
    """(the 3 curves, the pixels P, Q, R (3, 2)) of the cycle closing on the sides
    [L₁, L₂, L₃] (whole curves through the FOE pixel ``foe`` (2,), :func:`whole_side`),
    followed along the translations of ``flows`` (3 lists of StepFlow's, curve names
    ``names``, FOEs ``foes``), or None if no pair of samples on L₁ brackets a closure
    whose P, Q, R all lie where every translation's flow (``flows_all``) is usable
    (:func:`_usable`: near an FOE every loop closes within the noise) and that closes
    within ``tol`` px after the refinement (else the sign change was a jump of the loop
    map, e.g. a curve meeting a side on its other branch)."""
    spl = [CurveSpline.of(c) for c in sides]
    tf = spl[0].nearest(foe)[0]
    off = GROWTH ** np.arange(int(np.log(max(spl[0].hi - spl[0].lo, 2.0)) / np.log(GROWTH)) + 1)
    ts = np.concatenate([tf - off[::-1], tf + off])
    ts = ts[(ts >= spl[0].lo) & (ts <= spl[0].hi)]
    back, _, _ = _loop(flows, names, foes, spl, spl[0](ts))
    s = np.array([spl[0].nearest(b)[0] if np.isfinite(b).all() else np.nan for b in back]) - ts
    straddle = (ts[:-1] < tf) & (ts[1:] > tf)                          # the fixed point F_i itself
    for i in np.flatnonzero(np.isfinite(s[:-1]) & np.isfinite(s[1:]) & (np.sign(s[:-1]) != np.sign(s[1:]))
                            & ~straddle):
        a, b, sa, sb = ts[i], ts[i + 1], s[i], s[i + 1]
        for _ in range(SECANT_STEPS):
            root = a - sa * (b - a) / (sb - sa)
            closed, curves, pqr = _loop(flows, names, foes, spl, spl[0](np.array([root])))
            if not (np.isfinite(closed).all() and all(c is not None for c in curves[0])):
                break
            sr = spl[0].nearest(closed[0])[0] - root
            a, sa, b, sb = (a, sa, root, sr) if np.sign(sr) == np.sign(sb) else (root, sr, b, sb)
        else:
            if abs(sr) <= tol and _usable(flows_all, pqr[0]).all():
                return list(curves[0]), pqr[0]
    return None


def _side_drift(lines: dict) -> float:
    """The tracing error (px): RMS distance between the two tracings of each side, / √2,
    over the pixels of one whose nearest point on the other is inside it; 0 if no side
    was traced twice."""
    d = []
    for (a, b), c in lines.items():
        if a < b and (b, a) in lines:
            other = CurveSpline.of(lines[b, a])
            for p in c.pixels[::4]:
                t, dist = other.nearest(p)
                if other.lo < t < other.hi:
                    d.append(dist)
    return float(np.sqrt(np.mean(np.square(d)) / 2)) if d else 0.0


def _usable(flows, px: np.ndarray) -> np.ndarray:
    """(M,) bool: every translation's flow of the largest step is known at pixels px (M, 2)
    and at least 2 ``MIN_HOP_TRANSLATION`` long (hops shrink near an FOE, where chains stop)."""
    ok = np.ones(len(px), bool)
    for fl in flows:
        ok &= np.linalg.norm(flow_at(fl[-1].forward, px), axis=1) >= 2 * MIN_HOP_TRANSLATION
    return ok


@dataclass
class Construction:
    """The traced construction: curves (owner translation, FlowCurve), points (pixels
    (P, 2), the first 4 the FOEs) and each point's curves by construction (a curve traced
    through it, or one whose crossing it is), the sides' tracings ((a, b) → translation
    a's curve through F_b) and the cycles' pixels P, Q, R (C, 3, 2)."""

    curves: list = field(default_factory=list)
    sides: dict = field(default_factory=dict)
    pixels: list = field(default_factory=list)
    members: list = field(default_factory=list)
    cycles: list = field(default_factory=list)

    def curve(self, m: int, c: FlowCurve, *points: int) -> int:
        self.curves.append((m, c))
        for p in points:
            self.members[p].add(len(self.curves) - 1)
        return len(self.curves) - 1

    def point(self, px, curves=()) -> int:
        self.pixels.append(np.asarray(px, float))
        self.members.append(set(curves))
        return len(self.pixels) - 1


def _crossings(flows, con: Construction, fresh) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """(pixels (K, 2), curve pairs) of the crossings of the curves ``fresh`` with all the
    earlier ones of other translations, where they cross at a sine ≥ ``MIN_CROSSING_SINE``
    and every flow is usable (:func:`_usable`)."""
    spl = [CurveSpline.of(c) for _, c in con.curves]
    cand, pairs = [], []
    for ia in fresh:
        for ib in range(ia):
            if con.curves[ia][0] == con.curves[ib][0]:
                continue
            st = crossings(spl[ia], spl[ib])
            if not len(st):
                continue
            ga, gb = spl[ia].tangent(st[:, 0]), spl[ib].tangent(st[:, 1])
            sin = np.abs(ga[:, 0] * gb[:, 1] - ga[:, 1] * gb[:, 0]) / (
                np.linalg.norm(ga, axis=1) * np.linalg.norm(gb, axis=1))
            for x in spl[ia](st[sin >= MIN_CROSSING_SINE, 0]):
                cand.append(x)
                pairs.append((ia, ib))
    cand = np.asarray(cand).reshape(-1, 2)
    ok = _usable(flows, cand)
    return cand[ok], [pr for pr, k in zip(pairs, ok) if k]


def _new_points(flows, con: Construction, fresh: range, max_points: int) -> list[int]:
    """Up to max_points new points among the crossings of the curves ``fresh``
    (:func:`_crossings`), farthest first from the points so far."""
    cand, pairs = _crossings(flows, con, fresh)
    ref = np.asarray(con.pixels)
    out = []
    for _ in range(min(max_points, len(cand))):
        dist = np.linalg.norm(cand[:, None] - ref[None], axis=2).min(axis=1)
        i = int(np.argmax(dist))
        if dist[i] < 1.0:
            break
        out.append(con.point(cand[i], pairs[i]))
        ref = np.vstack([ref, cand[i]])
    return out


def construct(translations: Sequence[MotionFlow], flows: Sequence[Sequence[StepFlow]], *,
              passes: int = 0, max_points: int = 12, refine: bool = True) -> Construction:
    """The traced construction (module docstring) from 4 translations with their FOEs
    (``centre``) in the image, each refined by :func:`refine_foe` when ``refine``, and
    each one's checked step flows (:func:`.flow.step_flows`)."""
    if len(translations) != 4 or len(flows) != 4:
        raise SelfCalibrationError(f"the traced affine calibration takes exactly 4 translations, got {len(translations)}")
    if any(t.centre is None for t in translations):
        raise SelfCalibrationError("every translation needs its focus of expansion in the image")
    foes = [refine_foe(fl, t.centre, t.name) if refine else np.asarray(t.centre, float)
            for t, fl in zip(translations, flows)]
    names = [t.name for t in translations]
    con = Construction()
    for f in foes:
        con.point(f)
    lines = con.sides
    side: dict[tuple[int, int], list[int]] = {}
    for a, fl in enumerate(flows):
        others = [b for b in range(4) if b != a]
        for b, c in zip(others, trace(fl, np.array([foes[b] for b in others]), names[a])):
            if c is not None:
                lines[a, b] = c
                side.setdefault(tuple(sorted((a, b))), []).append(con.curve(a, c, b))
    fresh: list[int] = []
    tol = np.sqrt(3 * CHI2_1) * max(_side_drift(lines), NOISE_FLOOR)   # 3 curves' errors
    for i, j in itertools.permutations(range(4), 2):
        k, l = sorted(set(range(4)) - {i, j})
        sides = [whole_side(lines.get((i, m)), lines.get((m, i)), foes[i]) for m in (j, l, k)]
        if any(c is None for c in sides):
            continue
        tri = closing_triangle([flows[k], flows[j], flows[l]], [names[k], names[j], names[l]],
                               [foes[k], foes[j], foes[l]], sides, foes[i], flows, tol)
        if tri is None or (con.cycles and np.linalg.norm(np.asarray(con.cycles).reshape(-1, 2)[:, None]
                                                         - tri[1][None], axis=2).min() < 2.0):
            continue                                # none, or a triangle found before
        con.cycles.append(tri[1])
        p, q, r = (con.point(x, side[tuple(sorted((i, m)))]) for x, m in zip(tri[1], (j, l, k)))
        (ca, cc, cb), (mk, mj, ml) = tri[0], (k, j, l)
        con.curve(mk, ca, p, q)                     # P → Q along translation k
        con.curve(mj, cc, q, r)                     # Q → R along j
        con.curve(ml, cb, r, p)                     # R → P along l
        fresh += [p, q, r]
    since = len(con.sides)                          # curves whose crossings are not yet candidates
    for rnd in range(int(passes) + 1):
        for m, fl in enumerate(flows):
            todo = [p for p in fresh if not any(con.curves[c][0] == m for c in con.members[p])]
            for p, c in zip(todo, trace(fl, np.array([con.pixels[p] for p in todo]), names[m], foes[m])):
                if c is not None:
                    con.curve(m, c, p)
        if rnd == int(passes) or since == len(con.curves):
            break
        fresh = _new_points(flows, con, range(since, len(con.curves)), max_points)
        since = len(con.curves)
    cand, pairs = _crossings(flows, con, range(len(con.curves)))
    ref = cKDTree(np.asarray(con.pixels))
    for x, pr in zip(cand, pairs):                  # the other crossings: rays once their lines are known
        if not ref.query_ball_point(x, 1.0):
            con.point(x, pr)
    for p in range(4):                              # an FOE lies on every curve of its translation
        con.members[p] |= {c for c, (m, _) in enumerate(con.curves) if m == p}
    return con


def traced_affine(translations: Sequence[MotionFlow], flows: Sequence[Sequence[StepFlow]], *,
                  passes: int = 0, max_points: int = 12, refine: bool = True, rep=None) -> AffineFlowResult:
    """Rays up to a 3×3 transform from exactly 4 translations traced in their images
    (:func:`construct`, then steps 2–4 of :mod:`.flow_affine` on its points,
    :func:`.flow_affine.solve_points`, every curve's std across itself at least the
    tracing error); ``residuals`` gain "tracing_px", "cycles" (the triangles closed) and
    "foe_shift_px" (the largest FOE refinement, :func:`refine_foe`)."""
    con = construct(translations, flows, passes=passes, max_points=max_points, refine=refine)
    if not con.cycles:
        tr = [replace(t, tracing=f[-1]) for t, f in zip(translations, flows)]
        adv = cycle_advice(tr, flows[0][-1].forward.shape[1::-1])
        why = ("the predicted cycle points lie where the flow is usable, but the traced curves did not close "
               "there (the flow is unknown along the way: no texture?)" if adv.suits else adv.message)
        raise SelfCalibrationError(f"no cycle of the 4-translation construction closes ({len(con.sides)} of the "
                                   f"12 sides traced): {why}")
    drift = max(_side_drift(con.sides), NOISE_FLOOR)
    splines = [replace(sp, sigma=max(sp.sigma, drift)) for sp in (CurveSpline.smoothed(c) for _, c in con.curves)]
    px = np.asarray(con.pixels)
    cov = np.repeat(drift ** 2 * np.eye(2)[None], len(px), axis=0)
    noise = float(np.median([pixel_noise(c.pixels) for _, c in con.curves]))
    res = solve_points(splines, np.array([m for m, _ in con.curves]), px, cov, con.members, noise, rep)
    shift = max(float(np.linalg.norm(con.pixels[m] - t.centre)) for m, t in enumerate(translations))
    return AffineFlowResult(res.pixels, res.directions,
                            {**res.residuals, "tracing_px": drift, "cycles": len(con.cycles),
                             "foe_shift_px": shift}, res.warnings)


def calibrate_translations(sequences, *, passes: int = 0, max_points: int = 12, refine: bool = True,
                           rep=None) -> AffineFlowResult:
    """Rays up to a 3×3 transform from the images of exactly 4 pure translations
    (``sequences``: 4 lists of ≥ 2 frames at a constant step, FOEs in the image): their
    checked step flows (:func:`.flow.step_flows`), FOEs (the fixed point of the measured
    one-step flow, else the common point of :func:`.flow.motion_flow`'s curves), then
    :func:`traced_affine`."""
    seqs = list(sequences)
    if len(seqs) != 4:
        raise SelfCalibrationError(f"the traced affine calibration takes exactly 4 translations, got {len(seqs)}")
    flows = [step_flows(s) for s in seqs]
    mfs = []
    for m, (s, fl) in enumerate(zip(seqs, flows)):
        f = fl[0]
        foe = flow_fixed_point(np.where(f.measured[..., None], f.forward, np.nan), expanding=True)
        mfs.append(MotionFlow(f"trans{m + 1}", "translation", (), foe) if foe is not None
                   else motion_flow(s, "translation", f"trans{m + 1}"))
    return traced_affine(mfs, flows, passes=passes, max_points=max_points, refine=refine, rep=rep)
