"""Pixels whose rays pass through given points: Levenberg–Marquardt on (u, v).

Used by models without a closed-form projection (generic models, simulated mirror
cameras)::

    px = search_project(ray_fn, X, start)                       # finite differences
    px = search_project(ray_fn, X, start, ray_jac=jac_fn)       # analytic Jacobians
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .base import normalize

RayFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
#: pixels (M, 2) -> (origins, unit directions (M, 3), d origins, d directions / d(u, v) (M, 3, 2))
RayJacFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]


def _fd_jacobian(resid, pa: np.ndarray, Xa: np.ndarray, ra: np.ndarray, step: float):
    """(J (M, 3, 2), live (M,) bool) of resid(pixels, points) at pixels pa (M, 2): central
    differences, one-sided where only one side is defined; live: a side is defined."""
    J = np.empty((len(pa), 3, 2))
    live = np.ones(len(pa), bool)
    for k in range(2):
        e = np.zeros(2)
        e[k] = step
        rp, rm = resid(pa + e, Xa), resid(pa - e, Xa)
        fp, fm = np.isfinite(rp).all(axis=1), np.isfinite(rm).all(axis=1)
        J[:, :, k] = np.where((fp & fm)[:, None], (rp - rm) / (2 * step),
                              np.where(fp[:, None], (rp - ra) / step, (ra - rm) / step))
        live &= fp | fm
    return J, live


def normalized_with_jacobian(v: np.ndarray, dv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v / |v| (M, 3), its derivative (M, 3, 2)) from vectors v (M, 3) and dv (M, 3, 2)."""
    n = np.sqrt(np.einsum("ij,ij->i", v, v))
    d = v / n[:, None]
    return d, (dv - d[:, :, None] * np.einsum("mk,mkj->mj", d, dv)[:, None, :]) / n[:, None, None]


def _analytic_jacobian(ray_jac: RayJacFn, pa: np.ndarray, Xa: np.ndarray):
    """(J (M, 3, 2), live (M,) bool) of r = normalize(X - o) - d at pixels pa (M, 2) from
    the rays' derivatives; live: the ray is defined there."""
    o, _d, do, dd = ray_jac(pa)
    J = normalized_with_jacobian(Xa - o, -do)[1] - dd
    return J, np.isfinite(J).all(axis=(1, 2))


def solve_2x2(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(M, 2) solutions of the 2×2 systems A (M, 2, 2) x = b (M, 2) by Cramer's rule."""
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.column_stack([(A[:, 1, 1] * b[:, 0] - A[:, 0, 1] * b[:, 1]) / det,
                                (A[:, 0, 0] * b[:, 1] - A[:, 1, 0] * b[:, 0]) / det])


def search_project(ray_fn: RayFn, points: np.ndarray, start: np.ndarray, *,
                   tol: float = 1e-7, max_iter: int = 60, step: float = 1e-3,
                   ray_jac: RayJacFn | None = None) -> np.ndarray:
    """Pixels whose rays pass through ``points``, by Levenberg–Marquardt on (u, v).

    ray_fn: pixels (M, 2) -> (origins (M, 3), unit directions (M, 3)), NaN where undefined.
    points: (N, 3) in the model frame; start: (N, 2) initial pixels (NaN rows are skipped).
    Minimises r(u, v) = normalize(X - o) - d (3,), i.e. the angle, in radians, between
    the ray and the direction from its origin to X (0 only when X is on the ray, in front).
    step: finite-difference step in pixels (central differences, one-sided at the border
    of the defined area); ray_jac: the rays and their derivatives d/d(u, v) (see
    :data:`RayJacFn`) for analytic Jacobians instead.
    Returns pixels (N, 2); NaN where the search did not reach |r| < tol.
    """
    X = np.asarray(points, float)
    p = np.array(start, float)
    n = len(X)
    out = np.full((n, 2), np.nan)

    def resid(px: np.ndarray, Xs: np.ndarray) -> np.ndarray:
        o, d = ray_fn(px)
        return normalize(Xs - o) - d

    act = np.flatnonzero(np.isfinite(p).all(axis=1))
    r = np.full((n, 3), np.nan)
    if len(act):
        r[act] = resid(p[act], X[act])
    act = act[np.isfinite(r[act]).all(axis=1)]
    mu = np.full(n, 1e-8)
    for it in range(max_iter):
        if len(act) == 0:
            break
        pa, Xa, ra = p[act], X[act], r[act]
        J, live = (_fd_jacobian(resid, pa, Xa, ra, step) if ray_jac is None
                   else _analytic_jacobian(ray_jac, pa, Xa))
        JtJ = np.einsum("nki,nkj->nij", J, J)
        Jtr = np.einsum("nki,nk->ni", J, ra)
        cost = np.einsum("ni,ni->n", ra, ra)
        scale = np.einsum("nii->ni", JtJ) + 1e-300
        moved = np.zeros(len(act), bool)
        converged = cost < 1e-30
        shrink = np.ones(len(act))
        for _trial in range(10):
            todo = np.flatnonzero(live & ~moved & ~converged)
            if len(todo) == 0:
                break
            A = JtJ[todo] + (mu[act[todo]][:, None] * scale[todo])[:, :, None] * np.eye(2)
            delta = solve_2x2(A, -Jtr[todo]) * shrink[todo, None]
            cand = pa[todo] + delta
            fin = np.isfinite(cand).all(axis=1)
            rc = np.full((len(todo), 3), np.nan)
            if fin.any():
                rc[fin] = resid(cand[fin], Xa[todo[fin]])
            cc = np.einsum("ni,ni->n", rc, rc)
            defined = np.isfinite(cc)
            good = defined & (cc <= cost[todo])
            gi = todo[good]
            p[act[gi]], r[act[gi]] = cand[good], rc[good]
            mu[act[gi]] = np.maximum(mu[act[gi]] * 0.1, 1e-12)
            moved[gi] = True
            # converged: tiny step or zero residual; or stalled (at the border of the
            # defined area, or no ray through the point): after a few iterations, a
            # step that no longer decreases the cost by 1 %
            stall = 1e-12 if it < 6 else 1e-2
            converged[gi] |= ((np.abs(delta[good]).max(axis=1) < 1e-11) | (cc[good] < 1e-30)
                              | (cost[gi] - cc[good] <= stall * cost[gi]))
            # a step leaving the defined area is shortened; a step that does not
            # decrease the cost is damped
            left = todo[~defined]
            shrink[left] *= 0.3
            worse = todo[defined & ~good]
            mu[act[worse]] *= 10.0
            live[left] &= shrink[left] > 1e-6
            live[worse] &= mu[act[worse]] < 1e10
        act = act[live & moved & ~converged]
    err = np.linalg.norm(r, axis=1)
    good = np.isfinite(err) & (err < tol)
    out[good] = p[good]
    return out
