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
   point lying on ≥ 2 curves with known lines.

[!] With exactly 4 translations in general position the construction closes after the
first pass: the line through an FOE F_m and a diagonal point (F_i F_j) ∩ (F_k F_l) is always
one of the 6 lines F_i F_j (the diagonal point lies on two of them and every m is in
{i, j, k, l}), so only 7 directions are ever fixed, whatever the flow density; the
thesis's "roughly exponential growth" needs more translations, e.g. a fifth towards a
diagonal point (then planes through it and the other diagonal points are new). Fewer
than 8 fixed directions are refused.

"Points" are the FOEs (on every curve of their translation) and the crossings of curves
of different translations; crossings closer than ``tol_px`` merge into one point lying on
all their curves (a dense flow has a curve of each translation through every pixel;
here these are the curves that pass through the same point).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..geometry import unit
from .errors import SelfCalibrationError
from .flow_crossings import CurveSpline, crossings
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
    pairs = np.array(sorted(cKDTree(allpx).query_pairs(tol_px)), int).reshape(-1, 2)
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(allpx),) * 2)
    _, lab = connected_components(g, directed=False)
    out_px, out_mem = [], []
    for k in np.unique(lab):
        idx = np.flatnonzero(lab == k)
        foe = idx[idx < len(foes)]
        out_px.append(allpx[foe[0]] if len(foe) else allpx[idx].mean(axis=0))
        out_mem.append(set().union(*(mem[i] for i in idx)))
    order = np.argsort([min(np.flatnonzero(lab == k)) for k in np.unique(lab)], kind="stable")
    return np.asarray(out_px)[order], [out_mem[i] for i in order]


def _null(rows: np.ndarray) -> np.ndarray | None:
    """Least-squares unit vector orthogonal to the rows (m ≥ 2, 3), None if rank < 2."""
    s, vt = np.linalg.svd(rows)[1:]
    return vt[-1] if s[1] > 1e-9 * s[0] else None


def _propagate(mem: list[set], n_curves: int, seeds: dict[int, np.ndarray],
               rep=None) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray], int]:
    """Step 2 until nothing changes: (point directions, curve normals, rounds)."""
    dirs = dict(seeds)
    on = [[] for _ in range(n_curves)]
    for p, cs in enumerate(mem):
        for c in cs:
            on[c].append(p)
    rounds = 0
    while True:
        rounds += 1
        normals = {}
        for c in range(n_curves):
            known = [dirs[p] for p in on[c] if p in dirs]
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
    dirs, normals, rounds = _propagate(mem, len(splines), {m: _BASIS[m] for m in range(4)}, rep)
    idx = np.array(sorted(dirs))
    if len(idx) < 8:
        raise SelfCalibrationError(f"the construction closes after {len(idx)} directions (4 "
                                   "translations fix only their FOEs and the 3 diagonal points); add "
                                   "a translation towards a fixed direction, e.g. a diagonal point")
    res = [normals[c] @ dirs[p] for p in idx for c in mem[p] if c in normals]
    out = unit(np.array([dirs[p] for p in idx]))
    return AffineFlowResult(px[idx], out, {"plane_rms": float(np.sqrt(np.mean(np.square(res)))),
                                           "rounds": rounds, "curves_with_lines": len(normals)})
