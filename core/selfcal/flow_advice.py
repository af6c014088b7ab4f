"""Whether 4 translations suit the traced affine calibration, from their FOEs alone
(docs/algorithms.md §8): where the cycle points of :mod:`.flow_traced` will fall,
predicted after the matching and before the solve.

    tri = predicted_cycles(foes)          # (T, 3, 2) px: P, Q, R of each distinct triangle
    adv = cycle_advice(translations, (w, h))   # CycleAdvice: suits, message, nearest_px
    adv = motion_advice(motions, (w, h))  # the same for the motions of a solve, or None

A cycle starts at P on the side L₁ = F_i F_j, follows translation k's curve to
L₂ = F_i F_l, j's to L₃ = F_i F_k and l's back to L₁ (:func:`.flow_traced.construct`).
Under a pinhole every translational flow curve is the line through its FOE, so the loop
P ↦ P′ is a projectivity of L₁ fixing F_i, and the cycle's P is its other fixed point
(the harmonic conjugate of F_i with respect to F_j and the diagonal point
F_i F_j ∩ F_k F_l): P, Q, R follow from the 4 FOE pixels. It is a prediction, exact for
a pinhole; a lens's distortion bends the curves and moves the points (measured on the
rendered 320×240 fisheyes of benchmarks/selfcal_flow_traced.py: the figure is there).

The tracer keeps a triangle only where every translation's flow is usable (its
largest-step flow ≥ 2 ``MIN_HOP_TRANSLATION``: it vanishes at each FOE); the prediction
applies the same test to the predicted points, with each translation's flow
(``MotionFlow.tracing``) when known, and otherwise asks for ``NEAR_FOE_PX`` from every FOE.
A cycle point lies near F_i when F_i lies near F_j or near the line F_k F_l (its
harmonic conjugate then nearly coincides with it): the advice names the cause.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .flow import MIN_HOP_TRANSLATION
from .flow_curves import MotionFlow
from .matching import flow_at

#: px from every FOE a predicted cycle point needs when no flow is known to test it (the
#: distance at which the rendered fisheyes' 4-step flow reached 2 MIN_HOP_TRANSLATION)
NEAR_FOE_PX = 20.0


def _cross(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _h(p) -> np.ndarray:
    return np.array([p[0], p[1], 1.0])


def _loop_fixed_point(fi, fj, fk, fl) -> np.ndarray | None:
    """The loop's fixed point (2,) on F_i F_j other than F_i (module docstring), or None
    (no second real fixed point, or at infinity)."""
    hi, hj, hk, hl = map(_h, (fi, fj, fk, fl))
    l1, l2, l3 = np.cross(hi, hj), np.cross(hi, hl), np.cross(hi, hk)
    # P → Q = (P × F_k) × L₂ → R = (Q × F_j) × L₃ → P′ = (R × F_l) × L₁, each linear in P
    T = _cross(l1) @ _cross(hl) @ _cross(l3) @ _cross(hj) @ _cross(l2) @ _cross(hk)
    B = np.column_stack([hi / np.linalg.norm(hi), hj / np.linalg.norm(hj)])
    M = np.linalg.lstsq(B, T @ B, rcond=None)[0]                      # T on L₁ in the basis F_i, F_j
    w, v = np.linalg.eig(M)
    if np.iscomplexobj(w) and np.abs(w.imag).max() > 1e-12 * np.abs(w).max():
        return None
    v = v.real
    k = int(np.argmax(np.abs(v[1])))                                   # the one that is not F_i
    if abs(v[1, k]) < 1e-9 * np.abs(v[:, k]).max():
        return None
    p = B @ v[:, k]
    return None if abs(p[2]) <= 1e-12 * np.abs(p).max() else p[:2] / p[2]


def _meet(a, b, c, d) -> np.ndarray | None:
    """The intersection (2,) of the lines a b and c d, or None (parallel)."""
    x = np.cross(np.cross(_h(a), _h(b)), np.cross(_h(c), _h(d)))
    return None if abs(x[2]) <= 1e-12 * np.abs(x).max() else x[:2] / x[2]


def predicted_cycles(foes) -> np.ndarray:
    """(T, 3, 2) px: the pixels P, Q, R of each distinct cycle triangle of the construction
    on the 4 FOE pixels ``foes`` (4, 2), in the pinhole prediction (module docstring)."""
    f = np.asarray(foes, float).reshape(4, 2)
    out: list[np.ndarray] = []
    for i, j in itertools.permutations(range(4), 2):
        k, l = sorted(set(range(4)) - {i, j})
        p = _loop_fixed_point(f[i], f[j], f[k], f[l])
        if p is None:
            continue
        q = _meet(p, f[k], f[i], f[l])
        r = None if q is None else _meet(q, f[j], f[i], f[k])
        if r is None:
            continue
        tri = np.array([p, q, r])
        if not any(np.linalg.norm(t - tri[:, None], axis=2).min(axis=1).max() < 1.0 for t in out):
            out.append(tri)
    return np.array(out).reshape(-1, 3, 2)


@dataclass(frozen=True)
class CycleAdvice:
    """suits: a predicted triangle lies where the tracer can close it; message: one line
    for the user; cycles: the predicted triangles (T, 3, 2) px; usable: (T,) bool;
    nearest_px: the distance of the best triangle's nearest point to an FOE, px."""

    suits: bool
    message: str
    cycles: np.ndarray
    usable: np.ndarray
    nearest_px: float


def _usable(tri: np.ndarray, translations: Sequence[MotionFlow], foes: np.ndarray, image_size) -> np.ndarray:
    """(T,) bool: every point of each triangle (T, 3, 2) is inside the image and where
    every translation's flow is usable (module docstring)."""
    w, h = image_size
    pts = tri.reshape(-1, 2)
    ok = (pts >= 0).all(axis=1) & (pts[:, 0] <= w - 1) & (pts[:, 1] <= h - 1)
    for t, f in zip(translations, foes):
        if t.tracing is not None:
            ok &= np.linalg.norm(flow_at(t.tracing.forward, pts), axis=1) >= 2 * MIN_HOP_TRANSLATION
        else:
            ok &= np.linalg.norm(pts - f, axis=1) >= NEAR_FOE_PX
    return ok.reshape(-1, 3).all(axis=1)


def _cause(foes: np.ndarray, names: Sequence[str], tri: np.ndarray) -> str:
    """What to change: the FOE nearest to the triangle, and whether it lies near another
    FOE or near the line through two others."""
    d = np.linalg.norm(tri.reshape(-1, 2)[:, None] - foes[None], axis=2)
    a = int(np.unravel_index(np.argmin(d), d.shape)[1])
    others = [b for b in range(4) if b != a]
    sep = min(np.linalg.norm(foes[a] - foes[b]) for b in others)
    line = min(abs(np.linalg.det(np.array([foes[c] - foes[b], foes[a] - foes[b]])))
               / max(np.linalg.norm(foes[c] - foes[b]), 1e-9) for b, c in itertools.combinations(others, 2))
    return (f"the predicted cycle points lie within {d.min():.0f} px of the FOE of {names[a]}, where the flow "
            f"vanishes (it is {sep:.0f} px from the nearest FOE and {line:.0f} px from the line through two "
            "others): choose translation directions whose FOEs lie further apart, none near the line "
            "through two others")


def cycle_advice(translations: Sequence[MotionFlow], image_size) -> CycleAdvice:
    """Whether exactly 4 translations with FOEs (``centre``) suit the traced affine
    calibration (module docstring); image_size (w, h) px."""
    if len(translations) != 4 or any(t.centre is None for t in translations):
        msg = "the traced affine calibration takes exactly 4 translations, each with its FOE in the image"
        return CycleAdvice(False, msg, np.zeros((0, 3, 2)), np.zeros(0, bool), np.nan)
    foes = np.array([t.centre for t in translations], float)
    names = [t.name for t in translations]
    tri = predicted_cycles(foes)
    if not len(tri):
        return CycleAdvice(False, "no cycle triangle exists for these FOEs (three of them on a line?): choose "
                           "translation directions with no three coplanar", tri, np.zeros(0, bool), np.nan)
    ok = _usable(tri, translations, foes, image_size)
    near = np.linalg.norm(tri[:, :, None] - foes[None, None], axis=3).min(axis=(1, 2))
    best = int(np.argmax(np.where(ok, near + 1e9, near)))
    inside = ((tri >= 0) & (tri <= np.array(image_size) - 1)).all(axis=(1, 2))
    if ok.any():
        msg = (f"the FOEs suit the 4-translation construction: {int(ok.sum())} of {len(tri)} predicted cycle "
               f"triangles lie where the flow is usable, the best {near[best]:.0f} px from the nearest FOE")
    elif not inside.any():
        msg = ("every predicted cycle triangle leaves the image (predicted for straight flow curves: a "
               "fisheye's bend and move them): choose translation directions whose FOEs lie closer to the "
               "image centre")
    elif near[inside].max() >= NEAR_FOE_PX:
        msg = (f"the predicted cycle triangles inside the image lie where a translation's flow is unknown or "
               f"shorter than {2 * MIN_HOP_TRANSLATION} px (no texture there?): film a scene textured all "
               "over the image, or choose other translation directions")
    else:
        msg = _cause(foes, names, tri[int(np.argmax(np.where(inside, near, -1)))])
    return CycleAdvice(bool(ok.any()), msg, tri, ok, float(near[best]))


def motion_advice(motions: Sequence[MotionFlow], image_size) -> CycleAdvice | None:
    """:func:`cycle_advice` for the motions of a solve when they are exactly 4 translations
    (besides at most one rotation, which the affine path ignores); None otherwise."""
    trans = [m for m in motions if m.kind == "translation"]
    if len(trans) != 4 or sum(m.kind == "rotation" for m in motions) >= 2:
        return None
    return cycle_advice(trans, image_size)
