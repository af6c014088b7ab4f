"""Translations only → rays up to a 3×3 transform: the constructive affine algorithm of
docs/algorithms.md §8 (thesis §9.4).

    res = solve_affine(translations)         # ≥ 4 MotionFlow's, FOEs in the image
    res.pixels, res.directions               # (N, 2) px, (N, 3) unit; true rays ~ A @ d

A translational flow curve's rays lie in one plane through the motion direction (its
"line at infinity"); any 3×3 transform A of all directions keeps every such constraint,
so only A·D is recovered (and each direction only up to sign and scale). Steps:

1. the 4 FOE pixels get arbitrary directions (e₁, e₂, e₃, (1, 1, 1)/√3);
2. repeat until nothing changes: the line (plane normal, least squares) of every flow
   curve with ≥ 2 known directions; the direction (least-squares intersection) of every
   point lying on ≥ 2 curves with known lines. From ≥ 3 rays (lines) either is kept only
   when they agree within χ² of the round's robust residual scale (:func:`_consistent`),
   else a false merge of crossings would spread;
3. when step 2 stalls, close a cycle (:func:`cycle_point`) and go back to step 2;
4. after the growth, every direction and line is refit on all memberships together
   (:func:`_refine`, weighted by the inverse pixel variance across each curve), and only
   the rays whose curves cross at an effective angle of ≥ 30° are output
   (``MIN_CROSSING_SINE``).

[!] Step 2 alone closes after the first pass with exactly 4 translations: the line
through an FOE F_m and a diagonal point (F_i F_j) ∩ (F_k F_l) is always one of the 6
lines F_i F_j, so only the 4 FOEs and 3 diagonal points are fixed (7 directions), whatever
the flow density. The 4 translations still determine the rays (3 pencils of lines are
kept by the non-projective maps (x, y, z) ↦ (xᵏ, yᵏ, zᵏ) too, the 4th pencil forces
k = 1): the missing step is a cycle. A pixel P on a known line L₁ = F_i F_j, followed
along its curve of translation k to the line L₂ = F_i F_l, from there along translation
j's curve to L₃ = F_i F_k, and back along translation l's curve, returns to P only where
the composed perspectivities L₁ → L₂ → L₃ → L₁ (a projectivity of L₁ fixing F_i) have
their second fixed point. The pixels where the flow curves close such a triangle thus
get known directions (2 per side line, 12 in all), and step 2 grows from them.

"Points" are the FOEs (on every curve of their translation) and the crossings of curves
of different translations; crossings that agree within χ² of their covariances, and
whose curves all pass through the merged point, are one point lying on all their curves
(a dense flow has a curve of each translation through every pixel; here these are the
curves that pass through the same point). A point within χ² of two curves of one
translation keeps neither (:func:`_unambiguous`). Noise: each curve is a smoothing spline fitted
to its estimated pixel noise (:meth:`.CurveSpline.smoothed`), each FOE the weighted
common point of its curves (:func:`foe_fit`), each crossing's covariance follows from
its curves' and their angle; no tolerance is in pixels.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import unit
from .errors import SelfCalibrationError
from .flow_crossings import MIN_SIN, NOISE_FLOOR, CurveSpline, crossings, pixel_noise
from .flow_curves import MotionFlow

_BASIS = np.vstack([np.eye(3), np.full((1, 3), 1 / np.sqrt(3))])


@dataclass(frozen=True)
class AffineFlowResult:
    """pixels (N, 2) and unit directions (N, 3) up to one 3×3 transform (and per-ray sign);
    residuals: RMS of n·d over curve memberships, rounds, cycle points, curves with
    lines, the median estimated pixel noise of the curves (px); warnings."""

    pixels: np.ndarray
    directions: np.ndarray
    residuals: dict = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


#: χ² quantiles (probability 0.999) of 1 and 2 degrees of freedom: two estimates of one
#: quantity are merged (one point, a point on a curve) when their difference is within
#: these of its covariance; 1 in 1000 true coincidences is missed
CHI2_1 = 10.83
CHI2_2 = 13.82


def _normal(sp: CurveSpline, t) -> np.ndarray:
    """Unit normals (…, 2) of curve sp at parameters t."""
    return unit(sp.tangent(t) @ np.array([[0.0, 1.0], [-1.0, 0.0]]))


def foe_fit(own: list[CurveSpline], start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pixel (2,), covariance (2, 2) px²) of a translation's FOE: the common point of all
    its curves (they all pass through it), weighted least squares on their tangent lines
    near it (weights 1 / sigma²; Gauss–Newton from ``start``, the given FOE); ``start``
    with the curves' largest variance if fewer than 2 curves meet at an angle."""
    x = np.asarray(start, float)
    fallback = (x, max((sp.sigma for sp in own), default=NOISE_FLOOR) ** 2 * np.eye(2))
    for _ in range(4):
        ts = [sp.nearest(x)[0] for sp in own]
        n = np.array([_normal(sp, t) for sp, t in zip(own, ts)]).reshape(-1, 2)
        w = 1 / np.array([sp.sigma for sp in own]) ** 2
        info = np.einsum("n,ni,nj->ij", w, n, n)
        if len(own) < 2 or np.linalg.cond(info) > 1 / MIN_SIN ** 2:
            return fallback
        rhs = np.einsum("n,ni,n->i", w, n, np.einsum("ni,ni->n", n, [sp(t) for sp, t in zip(own, ts)]))
        x = np.linalg.solve(info, rhs)
    return x, np.linalg.inv(info)


def on_curve(sp: CurveSpline, x: np.ndarray, cov: np.ndarray) -> bool:
    """Whether pixel x (2,) with covariance cov (2, 2) lies on curve sp: its distance is
    within χ² (``CHI2_1``) of its variance across the curve plus the curve's."""
    t, d = sp.nearest(x)
    n = _normal(sp, t)
    return d ** 2 < CHI2_1 * (n @ cov @ n + sp.sigma ** 2)


def _crossing_cov(a: CurveSpline, b: CurveSpline, st: np.ndarray) -> np.ndarray:
    """(m, 2, 2) px² covariances of the crossings st (m, 2) of curves a and b: each curve
    moves across itself with std ``sigma``; the crossing is x = N⁻¹ c for the unit
    normals N (2 × 2) and offsets c."""
    na, nb = _normal(a, st[:, 0]), _normal(b, st[:, 1])
    inv = np.linalg.inv(np.stack([na, nb], axis=1))
    return np.einsum("nij,j,nkj->nik", inv, np.array([a.sigma, b.sigma]) ** 2, inv)


def _points(splines: list[CurveSpline], owner: np.ndarray, foes: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray, list[set]]:
    """(pixels (P, 2), covariances (P, 2, 2) px², curve memberships): the FOEs first (in order), then the merged
    crossings of curves of different translations. The FOEs are refined from their
    curves (:func:`foe_fit`) and lie on the other translations' curves that pass through
    them (:func:`on_curve`)."""
    px, mem, cov = [], [], []
    for a in range(len(splines)):
        for b in range(a + 1, len(splines)):
            if owner[a] == owner[b]:
                continue
            st = crossings(splines[a], splines[b])
            px.extend(splines[a](st[:, 0]))
            mem.extend({a, b} for _ in range(len(st)))
            cov.extend(_crossing_cov(splines[a], splines[b], st))
    fits = [foe_fit([sp for sp, o in zip(splines, owner) if o == m], f) for m, f in enumerate(foes)]
    foes, fcov = np.array([f for f, _ in fits]), np.array([c for _, c in fits])
    allpx = np.vstack([foes, np.asarray(px).reshape(-1, 2)])
    allcov = np.concatenate([fcov, np.asarray(cov).reshape(-1, 2, 2)])
    mem = [{c for c, sp in enumerate(splines) if owner[c] == m or on_curve(sp, f, fcov[m])}
           for m, f in enumerate(foes)] + mem
    px, cov, mem = _merge(allpx, allcov, mem, splines, len(foes))
    return px, cov, [_unambiguous(cs, owner) if p >= len(foes) else cs for p, cs in enumerate(mem)]


def _unambiguous(cs: set, owner: np.ndarray) -> set:
    """The curves cs of a point (not an FOE) less those of every translation with
    several of them: one flow curve of each translation passes through a pixel, so a
    point within the noise of two is where they are not told apart (near their FOE,
    where all of a translation's curves meet) and fixes neither's line."""
    count = np.bincount(owner[sorted(cs)], minlength=owner.max() + 1)
    return {c for c in cs if count[owner[c]] == 1}


def _merge(px: np.ndarray, cov: np.ndarray, mem: list[set], splines: list[CurveSpline],
           n_foes: int) -> tuple[np.ndarray, np.ndarray, list[set]]:
    """Points (pixels (Q, 2), covariances (Q, 2, 2), curve memberships) from the FOEs and crossings px (P, 2)
    (the first n_foes the FOEs) with covariances cov (P, 2, 2) and curves mem. The
    crossings, most precise first, each join the point nearest in Mahalanobis distance
    that is within χ² (``CHI2_2``) of their summed covariances and that each of its curves
    passes through (:func:`on_curve`), else start a point; a point's pixel is the
    inverse-covariance weighted mean of its crossings (an FOE's stays). Testing against
    the point, not the previous crossing, keeps chains of near ones from drifting, and
    the curves' test keeps a crossing at a grazing angle (long covariance) from joining
    a point its curves miss."""
    info = np.linalg.inv(cov)
    sd = np.sqrt(np.linalg.eigvalsh(cov)[:, -1])
    order = np.concatenate([np.arange(n_foes), n_foes + np.argsort(sd[n_foes:], kind="stable")])
    pts: list[dict] = []
    owner_of = np.full(len(px), -1)
    tree = cKDTree(px)
    for i in order:
        best, best_m2 = None, CHI2_2
        for j in tree.query_ball_point(px[i], np.sqrt(CHI2_2) * 2 * sd[i] + 3 * sd.min()):
            k = owner_of[j]
            if k < 0 or (i < n_foes and k < n_foes):
                continue
            q = pts[k]
            d = px[i] - q["px"]
            m2 = d @ np.linalg.solve(cov[i] + q["cov"], d)
            if m2 < best_m2 and all(on_curve(splines[c], q["px"], q["cov"]) for c in mem[i] - q["mem"]):
                best, best_m2 = k, m2
        if best is None:
            owner_of[i] = len(pts)
            pts.append({"px": px[i], "cov": cov[i], "info": info[i], "sum": info[i] @ px[i],
                        "mem": set(mem[i]), "foe": i < n_foes})
            continue
        owner_of[i] = best
        q = pts[best]
        q["mem"] |= mem[i]
        if not q["foe"]:
            q["info"] = q["info"] + info[i]
            q["sum"] = q["sum"] + info[i] @ px[i]
            q["cov"] = np.linalg.inv(q["info"])
            q["px"] = q["cov"] @ q["sum"]
    return np.array([q["px"] for q in pts]), np.array([q["cov"] for q in pts]), [q["mem"] for q in pts]


#: residuals |n · d| below this are round-off (the floor of the consistency scale)
_ROUND_OFF = 1e-9


def _fit(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(least-squares unit vector orthogonal to the unit rows (m ≥ 2, 3), its residuals
    rows · v), or None if rank < 2."""
    s, vt = np.linalg.svd(rows)[1:]
    return None if s[1] <= 1e-9 * s[0] else (vt[-1], rows @ vt[-1])


def _consistent(fits: dict, rows: dict) -> dict:
    """The fits (key → (vector, residuals)) that agree with their rows: every residual
    within √``CHI2_1`` σ, σ the robust scale (1.4826 × median |residual|) of all the
    overdetermined fits (≥ 3 rows) of this round, at least ``_ROUND_OFF``. A fit of
    ≥ 4 rows with one beyond it is refit without its worst row (a false membership, e.g.
    crossings merged that are distinct points) if it then agrees (with 3 rows the
    outlier cannot be told); else it is left out. Returns key → vector."""
    over = [np.abs(r) for _, r in fits.values() if len(r) > 2]
    sigma = max(1.4826 * float(np.median(np.concatenate(over))), _ROUND_OFF) if over else _ROUND_OFF
    lim = np.sqrt(CHI2_1) * sigma
    out = {}
    for k, (v, r) in fits.items():
        if len(r) > 2 and np.abs(r).max() > lim:
            keep = np.arange(len(r)) != np.argmax(np.abs(r))
            refit = _fit(rows[k][keep]) if keep.sum() >= 3 else None
            if refit is None or np.abs(refit[1]).max() > lim:
                continue
            v = refit[0]
        out[k] = v
    return out


def _propagate(on: list[list[int]], mem: list[set], seeds: dict[int, np.ndarray],
               rep=None) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray], int]:
    """Step 2 until nothing changes: (point directions, curve normals, rounds).
    on: the points of each curve; mem: the curves of each point. Each round's lines and
    directions are kept where consistent (:func:`_consistent`)."""
    dirs = dict(seeds)
    rounds = 0
    while True:
        rounds += 1
        rows = {c: np.asarray([dirs[p] for p in pts if p in dirs]) for c, pts in enumerate(on)}
        rows = {c: r for c, r in rows.items() if len(r) >= 2}
        normals = _consistent({c: f for c, r in rows.items() if (f := _fit(r)) is not None}, rows)
        rows = {p: np.asarray([normals[c] for c in cs if c in normals])
                for p, cs in enumerate(mem) if p not in dirs}
        rows = {p: r for p, r in rows.items() if len(r) >= 2}
        new = _consistent({p: f for p, r in rows.items() if (f := _fit(r)) is not None}, rows)
        if rep is not None:
            rep.check()
        if not new:
            return dirs, normals, rounds
        dirs.update(new)


def _smallest(m: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(unit vectors (K, 3) minimising vᵀ M v for the stacked 3×3 scatter matrices m of
    ``count`` unit rows each, whether each is defined: ≥ 2 rows of rank 2)."""
    w, v = np.linalg.eigh(m)
    return v[:, :, 0], (count >= 2) & (w[:, 1] > 1e-9 * np.maximum(w[:, 2], 1e-300))


#: the alternating least squares of :func:`_refine` stops when no direction moves by more
#: than this (rad) in a sweep (it converges linearly, slowly where few constraints tie a
#: ray to the rest: 200 sweeps left rays 10° off at σ = 1 px), or after ``_SWEEPS`` sweeps
_CONVERGED = 1e-9
_SWEEPS = 5000


def _refine(mem: list[set], n_curves: int, dirs: dict[int, np.ndarray], fixed: int,
            weights: dict[tuple[int, int], float]) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """All known directions refit together with the curve normals on every membership:
    minimise Σ w (n_c · d_p)² over points p on curves c, w = 1 / (the variance (px²) of
    p's distance across c: p's pixel covariance there plus the curve's), by alternating
    least squares (sweeps of all normals then all directions until converged), the first
    ``fixed`` points (the basis FOEs) held as the gauge of the 3×3 ambiguity. The growth
    fixes each direction from the first lines that reach it and passes its error on
    (lines nearly coincident at σ ~ 1 px put a wrong curve through a point, and the
    error compounds over the growth's generations); the refit spreads it over every
    constraint. Returns (the refined directions of the same points, curve normals)."""
    pts = np.array(sorted(dirs))
    pi = np.array([p for p in pts for c in sorted(mem[p])], int)
    ci = np.array([c for p in pts for c in sorted(mem[p])], int)
    w = np.array([weights[p, c] for p, c in zip(pi, ci)])
    d = np.zeros((len(mem), 3))
    d[pts] = [dirs[p] for p in pts]
    free = np.zeros(len(mem), bool)
    free[pts] = True
    free[:fixed] = False
    for _ in range(_SWEEPS):
        mc = np.zeros((n_curves, 3, 3))
        np.add.at(mc, ci, np.einsum("n,ni,nj->nij", w, d[pi], d[pi]))
        n, ok_c = _smallest(mc, np.bincount(ci, minlength=n_curves))
        b = ok_c[ci]
        mp = np.zeros((len(mem), 3, 3))
        np.add.at(mp, pi[b], np.einsum("n,ni,nj->nij", w[b], n[ci[b]], n[ci[b]]))
        nd, ok_p = _smallest(mp, np.bincount(pi[b], minlength=len(mem)))
        upd = free & ok_p
        nd = nd[upd] * np.sign(np.einsum("ij,ij->i", nd[upd], d[upd]))[:, None]
        step = np.linalg.norm(nd - d[upd], axis=1).max(initial=0.0)
        d[upd] = nd
        if step < _CONVERGED:
            break
    return {p: d[p] for p in pts}, {c: n[c] for c in np.flatnonzero(ok_c)}


#: rays are output only where their flow curves cross at an effective angle (sine) at
#: least this: a ray fixed by two planes at angle φ takes their errors 1/sin φ-fold (its
#: crossing moves that much along the curves); 1/2 caps it at twice an orthogonal crossing's
#: (at σ = 1 px the planes of the late, short-spanned curves are ~2° off, and crossings
#: at 5° put rays 20° off). The growth and the refit still use every crossing.
MIN_CROSSING_SINE = 0.5


def _crossing_sine(splines: list[CurveSpline], x: np.ndarray, cs: set) -> float:
    """Effective crossing sine of the curves cs at pixel x (2,): √(λ₁λ₂) / mean(λ) of
    the scatter Σ n nᵀ of their unit normals there (sin φ for two curves at angle φ; 1
    for normals spread evenly; 0 if all parallel)."""
    n = np.array([_normal(splines[c], splines[c].nearest(x)[0]) for c in cs]).reshape(-1, 2)
    lam = np.clip(np.linalg.eigvalsh(n.T @ n), 0.0, None)
    return float(np.sqrt(lam[0] * lam[1]) / max(lam.mean(), 1e-300))


def _membership_weights(px: np.ndarray, cov: np.ndarray, mem: list[set], splines: list[CurveSpline],
                        pts) -> dict[tuple[int, int], float]:
    """(point, curve) → 1 / variance (px⁻²) of the point's distance across the curve."""
    out = {}
    for p in pts:
        for c in mem[p]:
            n = _normal(splines[c], splines[c].nearest(px[p])[0])
            out[p, c] = 1.0 / (n @ cov[p] @ n + splines[c].sigma ** 2)
    return out


def cycle_point(x: np.ndarray, lines: np.ndarray, centres: np.ndarray) -> np.ndarray | None:
    """The second fixed point on line L₁ of the projectivity L₁ → L₂ → L₃ → L₁ made of
    the perspectivities from centres[0], centres[1], centres[2] (step 3).

    x (3,): the common point of the three lines, a fixed point; lines (3, 3): their unit
    normals L₁, L₂, L₃; centres (3, 3): unit directions of the FOEs of the curves followed
    (P → Q along centres[0], Q → R along centres[1], R → P along centres[2]). The closure
    (c₂ × P) · R(P) = 0 is a quadratic form in P on L₁ that vanishes at x; its other root
    is returned (unit), or None if the form is degenerate (a centre on a line: the
    perspectivity is not defined; or the root is x itself).
    """
    def r_of(p):
        q = np.cross(np.cross(centres[0], p), lines[1])
        return np.cross(np.cross(centres[1], q), lines[2])

    def form(a, b):
        return 0.5 * (np.cross(centres[2], a) @ r_of(b) + np.cross(centres[2], b) @ r_of(a))

    u = unit(x)
    v = unit(np.cross(lines[0], u))
    fv, buv = form(v, v), form(u, v)
    if max(abs(fv), abs(buv)) < 1e-9:
        return None
    d = unit(fv * u - 2 * buv * v)           # roots of f(cos·u + sin·v) with f(u) = 0
    return None if abs(d @ u) > 1 - 1e-9 else d


def _closures(on, mem, owner, dirs, normals) -> dict[int, np.ndarray]:
    """Step 3: directions of the unknown points P closing a cycle P → Q → R → P of flow
    curves of three different translations (a from P to Q on known line L₂, c from Q to R
    on known line L₃, b from R back to P on known line L₁), L₁, L₂, L₃ through one known
    point X. Several cycles through one P are averaged (signs aligned)."""
    found: dict[int, list] = {}

    def foe(c):                                    # the FOE point m is translation m's
        return dirs.get(owner[c])
    for p, cs in enumerate(mem):
        if p in dirs:
            continue
        l1s = [c for c in cs if c in normals]
        opens = [c for c in cs if c not in normals and foe(c) is not None]
        for a in opens:
            for q in on[a]:
                if q == p or q in dirs or not any(c in normals for c in mem[q]):
                    continue
                for c in mem[q]:
                    if c in normals or foe(c) is None or owner[c] == owner[a]:
                        continue
                    for r in on[c]:
                        if r in (p, q) or r in dirs or not any(o in normals for o in mem[r]):
                            continue
                        for b in set(opens) & mem[r]:
                            if len({owner[a], owner[b], owner[c]}) == 3:
                                found.setdefault(p, []).extend(
                                    _cycle(q, r, (a, c, b), l1s, mem, on, dirs, normals, foe))
    out = {}
    for p, ds in found.items():
        if not ds:
            continue
        ds = np.asarray(ds)
        out[p] = unit((ds * np.sign(ds @ ds[0])[:, None]).mean(axis=0))
    return out


def _cycle(q, r, curves, l1s, mem, on, dirs, normals, foe) -> list:
    """The cycle directions of P (curves a, c, b followed from P through Q and R) for
    every choice of the known lines at P (l1s), Q and R that meet in a known point."""
    out = []
    for l1 in l1s:
        for l2 in (c for c in mem[q] if c in normals):
            for l3 in (c for c in mem[r] if c in normals):
                ns = np.array([normals[l1], normals[l2], normals[l3]])
                xs = set(on[l1]) & set(on[l2]) & set(on[l3]) & dirs.keys()
                if not xs or np.abs(ns @ ns.T)[np.triu_indices(3, 1)].max() > 1 - 1e-9:
                    continue                        # not concurrent in a known point, or not 3 lines
                d = cycle_point(dirs[min(xs)], ns, np.array([foe(c) for c in curves]))
                if d is not None:
                    out.append(d)
    return out


def solve_affine(translations: Sequence[MotionFlow], rep=None) -> AffineFlowResult:
    """Rays up to a 3×3 transform from ≥ 4 translations whose FOEs (``centre``) are in
    the image, no 3 with collinear directions (the first 4 are the basis; checked by
    :mod:`.flow_checks`). Every tolerance comes from the curves' estimated pixel noise
    (:meth:`.CurveSpline.smoothed`)."""
    if len(translations) < 4:
        raise SelfCalibrationError(f"the affine calibration needs 4 translations, got {len(translations)}")
    splines, owner = [], []
    for m, t in enumerate(translations):
        for c in t.curves:
            if len(c.pixels) >= 3:
                splines.append(CurveSpline.smoothed(c))
                owner.append(m)
    foes = np.array([t.centre for t in translations], float)
    px, cov, mem = _points(splines, np.asarray(owner), foes)
    if rep is not None:
        rep.step("crossings of the translational flow curves")
    noise = float(np.median([pixel_noise(c.pixels) for t in translations for c in t.curves]))
    return solve_points(splines, np.asarray(owner), px, cov, mem, noise, rep)


def solve_points(splines: list[CurveSpline], owner: np.ndarray, px: np.ndarray, cov: np.ndarray,
                 mem: list[set], noise: float, rep=None) -> AffineFlowResult:
    """Steps 2–4 on given points: pixels px (P, 2) with covariances cov (P, 2, 2) px² and
    curve memberships mem (sets of indices into ``splines``, whose translations are
    ``owner`` (C,)); the first 4 points are the basis FOEs. noise: the curves' pixel
    noise reported (px). :func:`solve_affine` finds the points as the curves' merged
    crossings; :mod:`.flow_traced` knows them from the construction."""
    on = [[] for _ in splines]
    for p, cs in enumerate(mem):
        for c in cs:
            on[c].append(p)
    dirs, normals, rounds = _propagate(on, mem, {m: _BASIS[m] for m in range(4)}, rep)
    closed = 0
    while new := _closures(on, mem, owner, dirs, normals):
        closed += len(new)
        dirs, normals, more = _propagate(on, mem, {**dirs, **new}, rep)
        rounds += more
    if len(dirs) < 8:
        raise SelfCalibrationError(f"the construction closes after {len(dirs)} directions (4 translations "
                                   "alone fix their FOEs and diagonal points) and no flow curves close a "
                                   "cycle through a side line; trace more flow curves")
    dirs, normals = _refine(mem, len(splines), dirs, 4, _membership_weights(px, cov, mem, splines, dirs))
    idx = np.array(sorted(dirs))
    sharp = np.array([_crossing_sine(splines, px[p], mem[p]) >= MIN_CROSSING_SINE for p in idx])
    warnings = []
    if not sharp.all():
        warnings.append(f"{int((~sharp).sum())} rays left out: their flow curves cross at less than "
                        f"{np.degrees(np.arcsin(MIN_CROSSING_SINE)):.0f}° (their lines' errors grow more than "
                        f"{1 / MIN_CROSSING_SINE:.0f}-fold)")
    idx = idx[sharp]
    left = sum(1 for p, cs in enumerate(mem) if p not in dirs and sum(c in normals for c in cs) >= 2)
    if left:
        warnings.append(f"{left} crossings on ≥ 2 known lines got no direction: their lines disagree "
                        "beyond the noise (crossings merged that are distinct points)")
    res = [normals[c] @ dirs[p] for p in idx for c in mem[p] if c in normals]
    out = unit(np.array([dirs[p] for p in idx]))
    return AffineFlowResult(px[idx], out, {"plane_rms": float(np.sqrt(np.mean(np.square(res)))),
                                           "rounds": rounds, "cycle_points": closed,
                                           "curves_with_lines": len(normals), "pixel_noise": noise},
                            tuple(warnings))
