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

import itertools
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..geometry import unit
from .errors import SelfCalibrationError
from .flow_crossings import MIN_SIN, CurveSpline, crossings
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


def _points(splines: list[CurveSpline], owner: np.ndarray, foes: np.ndarray,
            tol_px: float) -> tuple[np.ndarray, list[set]]:
    """(pixels (P, 2), curve memberships): the FOEs first (in order), then the merged
    crossings of curves of different translations."""
    px, mem = [], []
    for a in range(len(splines)):
        for b in range(a + 1, len(splines)):
            if owner[a] == owner[b]:
                continue
            st = crossings(splines[a], splines[b])
            px.extend(splines[a](st[:, 0]))
            mem.extend({a, b} for _ in range(len(st)))
    allpx = np.vstack([foes, np.asarray(px).reshape(-1, 2)])
    mem = [{c for c, sp in enumerate(splines) if owner[c] == m or abs(sp.nearest(f)[1]) < tol_px}
           for m, f in enumerate(foes)] + mem
    groups = _clusters(allpx, mem, (splines, owner), np.arange(len(allpx)), len(foes), tol_px)
    out_px, out_mem = [], []
    for idx in sorted(groups, key=min):
        foe = idx[idx < len(foes)]
        out_px.append(allpx[foe[0]] if len(foe) else allpx[idx].mean(axis=0))
        out_mem.append(set().union(*(mem[i] for i in idx)))
    return np.asarray(out_px), out_mem


def _clusters(px: np.ndarray, mem: list[set], curves, idx: np.ndarray, n_foes: int,
              tol: float) -> list[np.ndarray]:
    """The crossings idx of px (P, 2) grouped by chains of distances < tol; a group (not an
    FOE's) whose curves are not one point (:func:`_linked`) is split into the largest
    such subsets (:func:`_split`)."""
    pairs = np.array(sorted(cKDTree(px[idx]).query_pairs(tol)), int).reshape(-1, 2)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(idx),) * 2)
    _, lab = connected_components(g, directed=False)
    out = []
    for k in np.unique(lab):
        sub = idx[lab == k]
        if len(sub) == 1 or (sub < n_foes).any():
            out.append(sub)
            continue
        link = _linked(px[sub].mean(axis=0), [mem[i] for i in sub], curves)
        out += _split(sub, mem, curves[1], link)
    return out


def _linked(at: np.ndarray, mems: list[set], curves) -> set:
    """Pairs of the curves of crossings ``mems`` near pixel ``at`` that meet there: they
    cross there, or they overlap (parallel there: two translations' curves along the line
    of their FOEs). curves: (splines, owner)."""
    splines, owner = curves
    cs = sorted(set().union(*mems))
    have = {frozenset(m) for m in mems}
    for k, a in enumerate(cs):
        for b in cs[k + 1:]:
            if owner[a] != owner[b] and frozenset((a, b)) not in have:
                ta, tb = (unit(splines[c].tangent(splines[c].nearest(at)[0])) for c in (a, b))
                if abs(ta[0] * tb[1] - ta[1] * tb[0]) < MIN_SIN:
                    have.add(frozenset((a, b)))
    return have


def _split(sub: np.ndarray, mem: list[set], owner, link: set) -> list[np.ndarray]:
    """A group of crossings as points: a pixel lies on one flow curve of each translation
    and every two of its curves meet there (``link``), so the largest set of curves with
    one a translation, all linked, is one point (its crossings); again on the rest; a
    crossing left over is a point of its own."""
    left, out = list(sub), []
    while len(left) > 1:
        cs = sorted(set().union(*(mem[i] for i in left)))
        by = {}
        for c in cs:
            by.setdefault(owner[c], []).append(c)
        best: tuple = ()
        for pick in itertools.product(*[v + [None] for v in by.values()]):
            pick = tuple(c for c in pick if c is not None)
            if len(pick) > len(best) and all(frozenset((a, b)) in link
                                             for k, a in enumerate(pick) for b in pick[k + 1:]):
                best = pick
        take = [i for i in left if mem[i] <= set(best)]
        if len(take) < 2:
            break
        out.append(np.array(take))
        left = [i for i in left if i not in take]
    return out + [np.array([i]) for i in left]


#: a point on ≥ 3 known lines whose least-squares direction misses one of them by more
#: than this (rad, normalised) is a false merge of crossings and stays unknown
_INCONSISTENT = 0.01


def _null(rows: np.ndarray) -> np.ndarray | None:
    """Least-squares unit vector orthogonal to the unit rows (m ≥ 2, 3); None if rank < 2,
    or if the rows are not consistent with one vector (m ≥ 3)."""
    s, vt = np.linalg.svd(rows)[1:]
    if s[1] <= 1e-9 * s[0] or (len(rows) > 2 and np.abs(rows @ vt[-1]).max() > _INCONSISTENT):
        return None
    return vt[-1]


def _propagate(on: list[list[int]], mem: list[set], seeds: dict[int, np.ndarray],
               rep=None) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray], int]:
    """Step 2 until nothing changes: (point directions, curve normals, rounds).
    on: the points of each curve; mem: the curves of each point."""
    dirs = dict(seeds)
    rounds = 0
    while True:
        rounds += 1
        normals = {}
        for c, pts in enumerate(on):
            known = [dirs[p] for p in pts if p in dirs]
            if len(known) >= 2 and (n := _null(np.asarray(known))) is not None:
                normals[c] = n
        new = {}
        for p, cs in enumerate(mem):
            if p in dirs:
                continue
            ns = [normals[c] for c in cs if c in normals]
            if len(ns) >= 2 and (d := _null(np.asarray(ns))) is not None:
                new[p] = d
        if rep is not None:
            rep.check()
        if not new:
            return dirs, normals, rounds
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


def solve_affine(translations: Sequence[MotionFlow], tol_px: float = 0.25, rep=None) -> AffineFlowResult:
    """Rays up to a 3×3 transform from ≥ 4 translations whose FOEs (``centre``) are in
    the image, no 3 with collinear directions (the first 4 are the basis; checked by
    :mod:`.flow_checks`). tol_px: crossings this close are one point."""
    if len(translations) < 4:
        raise SelfCalibrationError(f"the affine calibration needs 4 translations, got {len(translations)}")
    splines, owner = [], []
    for m, t in enumerate(translations):
        for c in t.curves:
            if len(c.pixels) >= 3:
                splines.append(CurveSpline.of(c))
                owner.append(m)
    foes = np.array([t.centre for t in translations], float)
    px, mem = _points(splines, np.asarray(owner), foes, tol_px)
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
