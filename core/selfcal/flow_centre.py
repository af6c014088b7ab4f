"""The centre pixel of a motion: the fixed point of its flow (docs/algorithms.md §8).

Synopsis::

    c = flow_fixed_point(flow)              # (2,) px or None: where the flow vanishes
    c = rotation_centre(curves)             # common centre of closed rotation curves
    c = translation_centre(curves)          # least-squares meeting point of translation curves

A rotation's centre pixel is where its axis pierces the image, a translation's is its
focus of expansion: in both the flow vanishes. :func:`flow_fixed_point` fits an affine
flow F(p) ≈ A (p − c) within ``radius`` px of a small flow and moves c to its zero,
three times, from a few seeds; it gives None when the zero lies outside the textured area
(farther than ``radius`` from the nearest known flow). The curve-based fall-backs are
for that case.
"""
from __future__ import annotations

import numpy as np

from .flow_curves import FlowCurve
from .flow_fit import fit_ellipse, fit_line


def flow_fixed_point(flow: np.ndarray, radius: float = 16.0, iters: int = 3, expanding: bool | None = None,
                     seeds: int = 3) -> np.ndarray | None:
    """(2,) pixel where the dense flow (H, W, 2) (NaN: unknown) vanishes, or None.

    Tried from the ``seeds`` smallest flows at least 2 · radius apart. expanding: True
    keeps only a fixed point the flow leaves (a focus of expansion: trace A > 0), False
    only one it enters (a focus of contraction); a translation seen beyond 180° has both.
    """
    ok = np.isfinite(flow).all(axis=2)
    if ok.sum() < 20:
        return None
    v, u = np.nonzero(ok)
    f = flow[v, u].astype(float)
    p = np.column_stack([u, v]).astype(float)
    tried: list[np.ndarray] = []
    for i in np.argsort(np.linalg.norm(f, axis=1)):
        if len(tried) >= seeds:
            break
        if any(np.linalg.norm(p[i] - t) < 2 * radius for t in tried):
            continue
        tried.append(p[i])
        found = _affine_zero(p, f, p[i], radius, iters, flow.shape[:2])
        if found is not None and (expanding is None or (np.trace(found[1]) > 0) == expanding):
            return found[0]
    return None


def _affine_zero(p, f, c, radius, iters, shape):
    """(zero c (2,), A (2, 2)) of the affine flow fitted within radius of c, moved to its
    zero ``iters`` times; None if it leaves the known flow or the image."""
    h, w = shape
    for _ in range(iters):
        near = np.linalg.norm(p - c, axis=1) <= radius
        if near.sum() < 20:
            return None
        X = np.column_stack([p[near] - c, np.ones(near.sum())])
        coef, *_ = np.linalg.lstsq(X, f[near], rcond=None)       # f ≈ (p − c) A^T + b
        A, b = coef[:2].T, coef[2]
        if abs(np.linalg.det(A)) < 1e-12:
            return None
        c = c - np.linalg.solve(A, b)
        if not np.isfinite(c).all():
            return None
    if np.min(np.linalg.norm(p - c, axis=1)) > radius / 2 or not (-0.5 <= c[0] <= w - 0.5 and -0.5 <= c[1] <= h - 0.5):
        return None
    return c, A


def rotation_centre(curves: list[FlowCurve]) -> np.ndarray | None:
    """Common centre of the closed curves: the ellipse centres regressed on size²
    ((a + b)² / 4) and taken at size 0 (the mean with fewer than 3 curves), or None."""
    fits = [fit_ellipse(c.pixels) for c in curves if c.closed and len(c.pixels) >= 5]
    if not fits:
        return None
    ctr = np.array([f.params[:2] for f in fits])
    size2 = np.array([((f.params[2] + f.params[3]) / 2) ** 2 for f in fits])
    if len(fits) < 3 or np.ptp(size2) < 1e-6 * max(size2.max(), 1.0):
        return ctr.mean(axis=0)
    X = np.column_stack([np.ones(len(fits)), size2])
    coef, *_ = np.linalg.lstsq(X, ctr, rcond=None)
    return coef[0]


def _meet(points: np.ndarray, dirs: np.ndarray) -> np.ndarray | None:
    """Least-squares intersection (2,) of lines (point, unit direction), or None if parallel."""
    n = np.column_stack([-dirs[:, 1], dirs[:, 0]])
    A = n.T @ n
    if np.linalg.cond(A) > 1e8:
        return None
    return np.linalg.solve(A, n.T @ np.einsum("ij,ij->i", n, points))


def translation_centre(curves: list[FlowCurve], image_size, near: float = 60.0) -> np.ndarray | None:
    """Focus of expansion (2,) px: where the curves' lines meet (least squares), then
    again with each line fitted to its pixels within ``near`` px of that point (curves are
    straight only for pinholes); None if the lines are parallel or it is outside the image."""
    c = None
    for _ in range(3):
        pts, dirs = [], []
        for cur in curves:
            p = cur.pixels
            if c is not None:
                close = p[np.linalg.norm(p - c, axis=1) <= near]
                p = close if len(close) >= 3 else p[np.argsort(np.linalg.norm(p - c, axis=1))[:5]]
            if len(p) >= 2 and np.ptp(p, axis=0).max() > 1.0:
                f = fit_line(p)
                pts.append(f.params[:2])
                dirs.append(f.params[2:])
        if len(pts) < 2:
            return None
        c = _meet(np.array(pts), np.array(dirs))
        if c is None:
            return None
    w, h = image_size
    return c if (-0.5 <= c[0] <= w - 0.5 and -0.5 <= c[1] <= h - 0.5) else None
