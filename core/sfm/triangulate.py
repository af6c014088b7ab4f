"""Triangulation of points from rays in one common frame (spec §7.2).

    tri = triangulate(origins, directions)        # (N, K, 3) each: K rays per point
    tri.points (N, 3), tri.cond (N,), tri.ok (N,) bool
    P = midpoint(origins, directions)             # closed form only

Mid-point: P = C⁻¹ Σ (I − B Bᵀ) A with C = Σ (I − B Bᵀ) over the rays (A origin, B unit
direction) that see the point (NaN rows = not seen). A point with fewer than 2 rays, or
with cond(C) above ``max_cond`` (nearly parallel rays), is NaN with ok False.
``optimal=True`` then minimises the ray–point cost Σ ‖(I − B Bᵀ)(P − A)‖² weighted by the
inverse squared depth (the angular error): a few vectorised Gauss–Newton steps with the
depths frozen per step, each of which is a weighted mid-point.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SfmError

MAX_COND = 1e6


@dataclass(frozen=True)
class Triangulation:
    """points (N, 3) (NaN where not triangulated), cond (N,) of C, ok (N,) bool."""

    points: np.ndarray
    cond: np.ndarray
    ok: np.ndarray


def _as_rays(origins, directions):
    o = np.asarray(origins, float)
    d = np.asarray(directions, float)
    if o.ndim == 2:
        o, d = o[None], d[None]
    if o.shape != d.shape or o.ndim != 3 or o.shape[-1] != 3:
        raise SfmError("triangulate: origins and directions must both be (N, K, 3)")
    seen = np.isfinite(o).all(-1) & np.isfinite(d).all(-1)
    n = np.linalg.norm(np.where(seen[..., None], d, 1.0), axis=-1, keepdims=True)
    if np.any(seen & (n[..., 0] <= 0)):
        raise SfmError("triangulate: a ray has a zero direction")
    return np.where(seen[..., None], o, 0.0), np.where(seen[..., None], d / n, 0.0), seen


def _normal_system(o, d, w):
    """Σ_k w (I − d dᵀ) and Σ_k w (I − d dᵀ) o for rays (N, K, 3), weights (N, K)."""
    P = np.eye(3) - d[..., :, None] * d[..., None, :]
    C = np.einsum("nk,nkij->nij", w, P)
    b = np.einsum("nk,nkij,nkj->ni", w, P, o)
    return C, b


def midpoint(origins, directions) -> np.ndarray:
    """(N, 3) mid-points of rays (N, K, 3) (or one point from (K, 3) rays → (1, 3)); NaN
    where fewer than 2 rays or C is singular."""
    o, d, seen = _as_rays(origins, directions)
    C, b = _normal_system(o, d, seen.astype(float))
    out = np.full((len(o), 3), np.nan)
    good = (seen.sum(1) >= 2) & (np.linalg.cond(C) < 1e12)
    if good.any():
        out[good] = np.linalg.solve(C[good], b[good][..., None])[..., 0]
    return out


def triangulate(origins, directions, *, optimal: bool = True, max_cond: float = MAX_COND,
                iterations: int = 5) -> Triangulation:
    """Triangulate N points from K rays each (module docstring).

    origins, directions: (N, K, 3), the rays in one frame, NaN rows where a view does
    not see the point; optimal: refine the mid-point on the depth-weighted ray–point
    cost; max_cond: largest accepted cond(C). Returns a :class:`Triangulation`.
    """
    o, d, seen = _as_rays(origins, directions)
    C, b = _normal_system(o, d, seen.astype(float))
    cond = np.full(len(o), np.inf)
    enough = seen.sum(1) >= 2
    if enough.any():
        cond[enough] = np.linalg.cond(C[enough])
    ok = enough & (cond <= max_cond)
    P = np.full((len(o), 3), np.nan)
    if ok.any():
        P[ok] = np.linalg.solve(C[ok], b[ok][..., None])[..., 0]
        if optimal:
            P[ok] = _refine(P[ok], o[ok], d[ok], seen[ok], iterations)
    return Triangulation(P, cond, ok)


def _refine(P, o, d, seen, iterations):
    """Steps on Σ ‖(I − d dᵀ)(P − o)‖² / depth² (depth = d·(P − o), frozen per step: the
    cost is then quadratic, its minimum one weighted mid-point)."""
    for _ in range(iterations):
        depth = np.einsum("nkj,nkj->nk", P[:, None] - o, d)
        w = np.where(seen & (depth > 0), 1.0 / np.maximum(depth, 1e-12) ** 2, 0.0)
        w = w / np.maximum(w.max(1, keepdims=True), 1e-300)
        C, b = _normal_system(o, d, w)
        good = ((w > 0).sum(1) >= 2) & (np.linalg.cond(C) < 1e12)
        if not good.any():
            break
        P = P.copy()
        P[good] = np.linalg.solve(C[good], b[good][..., None])[..., 0]
    return P
