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
   when they agree (all within 0.01 of it), else a false merge of crossings would spread;
3. when step 2 stalls, close a cycle (:func:`cycle_point`) and go back to step 2.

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
of different translations; crossings closer than ``tol_px`` merge into one point lying on
all their curves (a dense flow has a curve of each translation through every pixel;
here these are the curves that pass through the same point).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import unit
from .errors import SelfCalibrationError
from .flow_crossings import MIN_SIN, NOISE_FLOOR, CurveSpline, crossings
from .flow_curves import MotionFlow

_BASIS = np.vstack([np.eye(3), np.full((1, 3), 1 / np.sqrt(3))])


@dataclass(frozen=True)
class AffineFlowResult:
    """pixels (N, 2) and unit directions (N, 3) up to one 3×3 transform (and per-ray sign);
    residuals: RMS of n·d over curve memberships, rounds; warnings."""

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


def _foe(own: list[CurveSpline], start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


def _on(sp: CurveSpline, x: np.ndarray, cov: np.ndarray) -> bool:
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
    curves (:func:`_foe`) and lie on the other translations' curves that pass through
    them (:func:`_on`)."""
    px, mem, cov = [], [], []
    for a in range(len(splines)):
        for b in range(a + 1, len(splines)):
            if owner[a] == owner[b]:
                continue
            st = crossings(splines[a], splines[b])
            px.extend(splines[a](st[:, 0]))
            mem.extend({a, b} for _ in range(len(st)))
            cov.extend(_crossing_cov(splines[a], splines[b], st))
    fits = [_foe([sp for sp, o in zip(splines, owner) if o == m], f) for m, f in enumerate(foes)]
    foes, fcov = np.array([f for f, _ in fits]), np.array([c for _, c in fits])
    allpx = np.vstack([foes, np.asarray(px).reshape(-1, 2)])
    allcov = np.concatenate([fcov, np.asarray(cov).reshape(-1, 2, 2)])
    mem = [{c for c, sp in enumerate(splines) if owner[c] == m or _on(sp, f, fcov[m])}
           for m, f in enumerate(foes)] + mem
    return _merge(allpx, allcov, mem, splines, len(foes))


def _merge(px: np.ndarray, cov: np.ndarray, mem: list[set], splines: list[CurveSpline],
           n_foes: int) -> tuple[np.ndarray, np.ndarray, list[set]]:
    """Points (pixels (Q, 2), covariances (Q, 2, 2), curve memberships) from the FOEs and crossings px (P, 2)
    (the first n_foes the FOEs) with covariances cov (P, 2, 2) and curves mem. The
    crossings, most precise first, each join the point nearest in Mahalanobis distance
    that is within χ² (``CHI2_2``) of their summed covariances and that each of its curves
    passes through (:func:`_on`), else start a point; a point's pixel is the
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
            if m2 < best_m2 and all(_on(splines[c], q["px"], q["cov"]) for c in mem[i] - q["mem"]):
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
    directions are kept where consistent (:func:`_consistent`). Points on ≥ 3 known
    lines (checked) go first: those on just 2 (which no residual can check) wait for a
    round where no checked point is left, so that a false membership has the most
    chances to show before its errors spread."""
    dirs = dict(seeds)
    rounds, least = 0, 3
    while True:
        rounds += 1
        rows = {c: np.asarray([dirs[p] for p in pts if p in dirs]) for c, pts in enumerate(on)}
        rows = {c: r for c, r in rows.items() if len(r) >= 2}
        normals = _consistent({c: f for c, r in rows.items() if (f := _fit(r)) is not None}, rows)
        rows = {p: np.asarray([normals[c] for c in cs if c in normals])
                for p, cs in enumerate(mem) if p not in dirs}
        rows = {p: r for p, r in rows.items() if len(r) >= least}
        new = _consistent({p: f for p, r in rows.items() if (f := _fit(r)) is not None}, rows)
        if rep is not None:
            rep.check()
        if not new and least == 2:
            return dirs, normals, rounds
        least = 3 if new else 2
        dirs.update(new)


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
    :mod:`.flow_checks`). tol_px: crossings this close are one point."""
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
    idx = np.array(sorted(dirs))
    if len(idx) < 8:
        raise SelfCalibrationError(f"the construction closes after {len(idx)} directions (4 translations "
                                   "alone fix their FOEs and diagonal points) and no flow curves close a "
                                   "cycle through a side line; trace more flow curves")
    res = [normals[c] @ dirs[p] for p in idx for c in mem[p] if c in normals]
    out = unit(np.array([dirs[p] for p in idx]))
    return AffineFlowResult(px[idx], out, {"plane_rms": float(np.sqrt(np.mean(np.square(res)))),
                                           "rounds": rounds, "cycle_points": closed,
                                           "curves_with_lines": len(normals)})
