"""Trust warnings on a finished generic calibration (docs/algorithms.md §10.4, warnings 3, 4, 11).

Each function takes the calibration's posed data and returns the pixels it flags plus a
one-line warning (or ``None``), so the chain can add the warning and keep the pixels in
its record (:class:`core.calib.record.ChainRecord`) for the GUI to show:

* :func:`fixed_line_pairs` (warning 3): two grid poses related by a rotation about an
  axis lying in the grid's plane share that line of target points at the same 3D place,
  so the pixels that see it get no constraint from the pair;
* :func:`short_spread_rays` (warning 4): the points of a pixel lie close together along
  its ray, so the ray's direction (axial, non-central) is poorly determined;
* :func:`minimal_rays` (warning 11): non-central rays resting on exactly two grid
  points have no redundancy (their residual is zero whatever the noise).

Synopsis::

    pairs, px = fixed_line_pairs(R, t, Q, ids)         # R (K,3,3), t (K,3), Q (K,P,3)
    px, msg = short_spread_rays(X, origins, directions)  # X (P, K, 3) model frame
"""
from __future__ import annotations

import numpy as np

FIXED_LINE_TOL = 0.01      # relative: screw translation and axis height vs the grid size
SPREAD_MIN = 0.05          # a ray's points must spread over 5 % of their distance
SPREAD_WARN_FRACTION = 0.1  # warn when more than 10 % of the rays spread less
MINIMAL_WARN_FRACTION = 0.1


def _rotation_axis(R: np.ndarray) -> tuple[np.ndarray, float]:
    """(unit axis (3,), angle rad) of a rotation matrix."""
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    ang = float(np.arctan2(np.linalg.norm(w) / 2, (np.trace(R) - 1) / 2))
    if np.linalg.norm(w) < 1e-12:                     # identity or a half turn
        vals, vecs = np.linalg.eigh((R + R.T) / 2)
        return vecs[:, -1], ang
    return w / np.linalg.norm(w), ang


def fixed_line_pairs(R: np.ndarray, t: np.ndarray, Q: np.ndarray, ids,
                     tol: float = FIXED_LINE_TOL):
    """Pairs of planar grid poses related by a rotation about a line in the grid plane.

    R (K,3,3), t (K,3): poses (X = R Q + t); Q (K, P, 3): target points of each grid at
    P pixels (NaN where unseen, Z = 0); ids: (K,) names. A pair is flagged when the
    relative motion in grid i's target frame is a rotation (angle > 1°) whose axis lies
    in the plane z = 0: axis direction within ``tol`` rad of the plane, the axis line
    within ``tol`` × the grid size of it, and no translation along the axis.
    Returns (list of (id_i, id_j), (P,) bool of the pixels whose points, in grid i or j,
    lie within ``tol`` × the grid size of that line).
    """
    K, P = Q.shape[:2]
    flagged = np.zeros(P, bool)
    pairs = []
    fin = Q[np.isfinite(Q).all(axis=-1)]
    size = float(np.ptp(fin[:, :2], axis=0).max()) if len(fin) else 0.0
    size = size if size > 0 else 1.0
    for i in range(K):
        for j in range(i + 1, K):
            Rij = R[i].T @ R[j]                       # Q_i = Rij Q_j + tij
            tij = R[i].T @ (t[j] - t[i])
            a, ang = _rotation_axis(Rij)
            if ang < np.radians(1.0) or abs(a[2]) > tol:
                continue
            if abs(a @ tij) > tol * size:             # a screw, not a pure rotation
                continue
            # a point p of the axis: (I − Rij) p = tij, least squares (rank 2)
            p = np.linalg.lstsq(np.eye(3) - Rij, tij, rcond=None)[0]
            p = p - (p @ a) * a
            if abs(p[2]) > tol * size:
                continue
            pairs.append((str(ids[i]), str(ids[j])))
            for k, Qk in ((i, Q[i]), (j, Q[j])):
                if k == i:
                    W = Qk - p
                else:                                  # grid j's points in grid i's frame
                    W = Qk @ Rij.T + tij - p
                dist = np.linalg.norm(W - (W @ a)[:, None] * a, axis=1)
                flagged |= np.isfinite(dist) & (dist < tol * size)
    return pairs, flagged


def short_spread_rays(X: np.ndarray, origins: np.ndarray, directions: np.ndarray,
                      min_spread: float = SPREAD_MIN):
    """Rays whose points lie close together along them.

    X (P, M, 3): each pixel's posed points in the model frame (NaN rows unseen);
    origins, directions (P, 3): its ray (NaN where none). The spread is the extent of the
    points along the ray divided by their mean distance from the ray's origin; pixels
    with ≥ 2 points and a spread below ``min_spread`` are flagged.
    Returns (P,) bool.
    """
    has = np.isfinite(directions).all(axis=1)
    s = np.einsum("pmi,pi->pm", X - origins[:, None, :], np.where(has[:, None], directions, 0))
    ok = np.isfinite(s)
    n = ok.sum(axis=1)
    lo = np.where(ok, s, np.inf).min(axis=1)
    hi = np.where(ok, s, -np.inf).max(axis=1)
    depth = np.where(ok, np.abs(s), 0).sum(axis=1) / np.maximum(n, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = (hi - lo) / depth
    return has & (n >= 2) & np.isfinite(rel) & (rel < min_spread)


def spread_warning(flagged: np.ndarray, n_rays: int, kind: str) -> str | None:
    """Warning 4 when more than SPREAD_WARN_FRACTION of the rays are flagged (not central:
    a central ray is fixed by its centre)."""
    if kind == "central" or n_rays == 0 or flagged.sum() <= SPREAD_WARN_FRACTION * n_rays:
        return None
    return (f"{int(flagged.sum())} of {n_rays} rays have their grid points within "
            f"{SPREAD_MIN:.0%} of their distance of each other: their directions are poorly "
            "determined; place grids at more different distances")


def minimal_rays(n_points: np.ndarray, kind: str) -> tuple[np.ndarray, str | None]:
    """Warning 11 for non-central rays on exactly two grid points (4 dof, 4 equations).

    n_points (P,): posed points per ray (0 where none). Returns ((P,) bool, warning or
    None; the warning when more than MINIMAL_WARN_FRACTION of the rays are minimal)."""
    n_points = np.asarray(n_points)
    minimal = (n_points == 2) if kind == "noncentral" else np.zeros(len(n_points), bool)
    n_rays = int((n_points >= 2).sum())
    if not n_rays or minimal.sum() <= MINIMAL_WARN_FRACTION * n_rays:
        return minimal, None
    return minimal, (f"{int(minimal.sum())} of {n_rays} non-central rays rest on only two "
                     "grid points: no redundancy there (their residual is zero whatever the "
                     "noise); add grids or use dense matches")
