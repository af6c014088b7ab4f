"""Rays from the posed grid points seen by each pixel (docs/algorithms.md §3.4, §4.5, §5.4).

Synopsis::

    o, d = fit_ray_noncentral(X)                          # X (M, 3), M ≥ 2
    D = fit_rays_central(O, [X_0, X_1, ...])              # one unit direction per group
    o, d = fit_ray_axial(X, axis_point, axis_dir)         # ray forced to meet the axis
    origins, directions, n = fit_rays(table, R, t, "noncentral")

Frames: all points and rays are in the model frame (grid 0). Directions are unit
and point from the origin toward the grid points (``X = o + λ d``, λ > 0).
Origins: the centre (central), the ray's point on the axis (axial), the ray's
point closest to a reference point (non-central; by default the point nearest to
all rays, the "natural origin" of docs/algorithms.md §1).
"""
from __future__ import annotations

import numpy as np

from core.geometry import unit

MIN_POINTS = {"central": 1, "axial": 2, "noncentral": 2}


def _principal(S: np.ndarray) -> np.ndarray:
    """Eigenvector of the largest eigenvalue of each symmetric (…, 3, 3) matrix."""
    _, V = np.linalg.eigh(S)
    return V[..., :, -1]


def _batch_stats(X: np.ndarray):
    """X (P, M, 3) with NaN rows → (n (P,), centroid (P,3), scatter (P,3,3)) over finite rows."""
    ok = np.isfinite(X).all(axis=-1)
    n = ok.sum(axis=1)
    Xz = np.where(ok[..., None], X, 0.0)
    c = Xz.sum(axis=1) / np.maximum(n, 1)[:, None]
    Y = np.where(ok[..., None], X - c[:, None, :], 0.0)
    return n, c, np.einsum("pmi,pmj->pij", Y, Y)


def _orient(d: np.ndarray, o: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Flip each d (P,3) so that Σ d·(X - o) > 0 over the finite rows of X (P, M, 3)."""
    ok = np.isfinite(X).all(axis=-1)
    proj = np.where(ok, np.einsum("pmi,pi->pm", np.where(ok[..., None], X, 0.0) - o[:, None, :], d),
                    0.0).sum(axis=1)
    return np.where((proj < 0)[:, None], -d, d)


def closest_point_to_lines(o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Point minimising the summed squared distance to lines (o (N,3), unit d (N,3)).

    docs/algorithms.md §7.2 mid-point; NaN rows are ignored. Returns (3,), NaN when the lines are
    all parallel (the system is singular).
    """
    ok = np.isfinite(o).all(1) & np.isfinite(d).all(1)
    o, d = o[ok], d[ok]
    if len(o) < 2:
        return np.full(3, np.nan)
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    C = P.sum(0)
    if np.linalg.cond(C) > 1e12:
        return np.full(3, np.nan)
    return np.linalg.solve(C, np.einsum("nij,nj->i", P, o))


def fit_lines(X: np.ndarray, ref: np.ndarray | None = None):
    """Batched non-central line fit (docs/algorithms.md §5.4).

    X: (P, M, 3) points of each of P pixels, NaN rows where a grid does not see it.
    ref: (3,) reference point, or None for the point nearest to all fitted lines.
    Returns (origins (P,3), directions (P,3), n (P,)); origins are the feet of the
    perpendiculars from ref (centroids when ref cannot be found), NaN where n < 2.
    """
    n, c, S = _batch_stats(X)
    good = n >= 2
    d = np.full((len(X), 3), np.nan)
    if good.any():
        d[good] = _principal(S[good])
    if ref is None:
        ref = closest_point_to_lines(c, d)
    o = c.copy()
    if np.all(np.isfinite(ref)):
        o = c + np.einsum("pi,pi->p", ref - c, d)[:, None] * d
    d = _orient(d, o, X)
    o[~good] = np.nan
    d[~good] = np.nan
    return o, d, n


def fit_ray_noncentral(points: np.ndarray, ref: np.ndarray | None = None):
    """Line through ≥ 2 points (M, 3): centroid + principal direction (docs/algorithms.md §5.4).

    Returns (o (3,), d (3,) unit). With ref (3,), o is the line's point closest to
    ref and d points away from it toward the points; without, o is the centroid and
    d is oriented so that its largest-magnitude component is positive.
    """
    X = np.asarray(points, float)[None]
    if ref is None:
        o, d, n = fit_lines(X, ref=np.full(3, np.nan))
        o, d = o[0], d[0]
        if n[0] >= 2 and d[np.argmax(np.abs(d))] < 0:
            d = -d
        return o, d
    o, d, _ = fit_lines(X, ref=np.asarray(ref, float))
    return o[0], d[0]


def fit_central(X: np.ndarray, center: np.ndarray):
    """Batched rays through the centre (docs/algorithms.md §3.4).

    X: (P, M, 3) with NaN rows; center (3,). Returns (directions (P,3), n (P,)),
    NaN where a pixel has no point. D is the principal eigenvector of
    Σ (X - O)(X - O)ᵀ, oriented so that Σ D·(X - O) > 0.
    """
    ok = np.isfinite(X).all(axis=-1)
    n = ok.sum(axis=1)
    Y = np.where(ok[..., None], X - center, 0.0)
    S = np.einsum("pmi,pmj->pij", Y, Y)
    d = np.full((len(X), 3), np.nan)
    good = n >= 1
    if good.any():
        d[good] = _principal(S[good])
    d = _orient(d, np.broadcast_to(center, d.shape), X)
    return d, n


def fit_rays_central(center: np.ndarray, groups: list[np.ndarray]) -> np.ndarray:
    """Unit directions (G, 3) of the rays through ``center`` (3,) fitted to each group (M_g, 3)."""
    M = max((len(g) for g in groups), default=0)
    X = np.full((len(groups), max(M, 1), 3), np.nan)
    for i, g in enumerate(groups):
        X[i, :len(g)] = g
    return fit_central(X, np.asarray(center, float))[0]


def fit_axial(X: np.ndarray, axis_point: np.ndarray, axis_dir: np.ndarray):
    """Batched rays forced to meet the axis (docs/algorithms.md §4.5).

    The unconstrained line is fitted first; its point nearest the axis is projected
    onto the axis, and the direction is refitted through that axis point.
    X: (P, M, 3) with NaN rows; axis_point (3,), axis_dir (3,).
    Returns (origins on the axis (P,3), directions (P,3), n (P,)), NaN where n < 2.
    """
    A = np.asarray(axis_point, float)
    D = unit(np.asarray(axis_dir, float))
    n, c, S = _batch_stats(X)
    good = n >= 2
    du = np.full((len(X), 3), np.nan)
    if good.any():
        du[good] = _principal(S[good])
    # parameter s of the axis point closest to each line c + μ du
    w = A - c
    b = du @ D
    dd = np.einsum("pi,pi->p", du, w)
    e = w @ D
    den = 1.0 - b ** 2
    par = den < 1e-12
    s = np.where(par, -e, (b * dd - e) / np.where(par, 1.0, den))
    o = A + s[:, None] * D
    ok = np.isfinite(X).all(axis=-1)
    Y = np.where(ok[..., None], X - o[:, None, :], 0.0)
    d = np.full((len(X), 3), np.nan)
    if good.any():
        d[good] = _principal(np.einsum("pmi,pmj->pij", Y, Y)[good])
    d = _orient(d, o, X)
    o[~good] = np.nan
    d[~good] = np.nan
    return o, d, n


def fit_ray_axial(points: np.ndarray, axis_point: np.ndarray, axis_dir: np.ndarray):
    """One ray (o on the axis (3,), d (3,)) fitted to ≥ 2 points (M, 3) and meeting the axis."""
    o, d, _ = fit_axial(np.asarray(points, float)[None], axis_point, axis_dir)
    return o[0], d[0]


def posed_points(table, R: np.ndarray, t: np.ndarray, grids=None) -> np.ndarray:
    """Model-frame points X (P, K', 3) = R_k Q_kp + t_k of a PixelTable.

    R (K,3,3), t (K,3) aligned with ``table.image_ids``; grids whose pose is NaN are
    skipped, as are those not in ``grids`` (indices) when given. NaN where unseen.
    """
    R = np.asarray(R, float)
    t = np.asarray(t, float)
    ks = range(len(table.image_ids)) if grids is None else list(grids)
    ks = [k for k in ks if np.all(np.isfinite(R[k])) and np.all(np.isfinite(t[k]))]
    if not ks:
        return np.full((len(table.pixels), 0, 3), np.nan)
    Q = table.Q[ks]                                       # (K', P, 3)
    X = np.einsum("kij,kpj->kpi", R[ks], Q) + t[ks][:, None, :]
    return np.transpose(X, (1, 0, 2))


def fit_rays(table, R, t, kind: str, center=None, axis=None, grids=None, ref=None):
    """Rays of every pixel of a PixelTable from its posed grid points (algorithms.md §5.3–§5.4).

    table: core.calib.pixels.PixelTable (K grids, P pixels); R (K,3,3), t (K,3) grid
    poses in the model frame (NaN rows for grids not posed); kind: "central",
    "axial" or "noncentral"; center (3,) for central; axis = (axis_point (3,),
    axis_dir (3,)) for axial; grids: indices of the grids to use (default: all posed);
    ref: non-central reference point for the origins (see :func:`fit_lines`).
    Returns (origins (P,3), directions (P,3) unit, n_points (P,) int); rows are NaN
    where a pixel has fewer points than the kind needs (central ≥ 1, else ≥ 2).
    """
    X = posed_points(table, R, t, grids)
    if kind == "central":
        if center is None:
            raise ValueError("fit_rays: a central model needs its centre")
        C = np.asarray(center, float)
        d, n = fit_central(X, C)
        o = np.where(np.isfinite(d).all(1)[:, None], C, np.nan)
        return o, d, n
    if kind == "axial":
        if axis is None:
            raise ValueError("fit_rays: an axial model needs its axis (point, direction)")
        return fit_axial(X, axis[0], axis[1])
    if kind == "noncentral":
        return fit_lines(X, ref)
    raise ValueError(f"fit_rays: unknown kind {kind!r}")
