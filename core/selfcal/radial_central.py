"""The central rank-1 factorisation fitted on the matches (docs/algorithms.md §9.3 step 5).

Why not factorise the per-circle solutions. A chessboard (or any partial view of the
plane) covers a short arc of most distortion circles. On an arc of half-width δ the
columns of a circle's 6-column system are functions of (1, cos β, sin β) that agree to
O(δ²), so its null vector Σ has a second, nearly null direction (measured on
ros_fisheye_mono_8x6: s5/s4 of Γ ≈ 0.1 on every circle) along which it is fixed by the
matches' errors alone. Each Σ then fits its own circle's matches but not the rank-1
structure, and the factorisation of K built from them is far off (4–8° of ray angle on
the real sets, even with exact matches). The structure is known: every circle i of
direction j has Σ_ij ∝ (p_i M_j, q_i B_j) (the central cones (p_i, q_i) = (sin θ_i,
cos θ_i), the motion and plane in M_j (4,) and B_j (2,), the tail (b23, b13) shared by
all circles). This module fits that model, the thesis's factorisation K = L M, directly
on every inlier match of every circle and direction, by alternating least squares (as
Tomasi–Kanade factorisations with missing data are fitted): with the cones fixed, each
direction's (M_j, B_j) is the null vector of a 6-column system over all its circles; with
the motions fixed, each circle's (p_i, q_i) is the null vector of a 2-column system over
all its matches in all directions. Rows are weighted to pixels (the azimuth error at the
other image's radius, as :func:`~.radial_circles.circle_residuals`) and, beyond ``cap``,
down-weighted as a Huber loss. The fit is started from the per-circle factorisation and
from equidistant profiles over a range of fields of view; the lowest truncated RMS wins.

Synopsis::

    rows = [direction_rows(pol, label) for ...]          # one DirectionRows per direction
    fit = central_fit(rows, n, start_angles)             # MatchFactor
    fit.theta, fit.sigma_hat, fit.rms_px
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SelfCalibrationError
from .radial_circles import Polar
from .radial_factor import oriented_angles
from .radial_geometry import azimuth_rows

#: Fields of view (deg, the ray angle at the outermost circle) of the equidistant starts:
#: pinhole to catadioptric (beyond 90°), as the joint refinement's starts.
START_FOV_DEG = (20.0, 45.0, 70.0, 85.0, 115.0, 150.0)
START_ROUNDS = 6            # alternations per start …
ROUNDS = 60                 # … and for the best one


@dataclass(frozen=True)
class DirectionRows:
    """One direction's matches on the common circles: rows (m, 6) of Γ, label (m,) circle
    index, r_other (m,) px, cos β and sin β (m,) of the reference pixels."""

    rows: np.ndarray
    label: np.ndarray
    r_other: np.ndarray
    cb: np.ndarray
    sb: np.ndarray


def direction_rows(pol: Polar, label: np.ndarray) -> DirectionRows:
    """The rows of matches (polar coordinates ``pol``) on circles ``label`` (m,)."""
    return DirectionRows(azimuth_rows(pol.alpha, pol.beta), np.asarray(label), pol.r_other,
                         np.cos(pol.beta), np.sin(pol.beta))


@dataclass(frozen=True)
class MatchFactor:
    """theta (n,) rad in [0, π) oriented outwards, before any gauge; pq (n, 2) the cones'
    lines; M (J, 4), B (J, 2) per direction; sigma_hat (J, n, 6) = (p_i M_j, q_i B_j);
    rms_px: truncated RMS (at ``cap``) azimuth error of the fitted matches; start: the
    winning start."""

    theta: np.ndarray
    pq: np.ndarray
    M: np.ndarray
    B: np.ndarray
    sigma_hat: np.ndarray
    rms_px: float
    start: str


def _terms(d: DirectionRows, pq: np.ndarray, M: np.ndarray, B: np.ndarray):
    """Per match: the algebraic residual, ‖(X, Y)‖ and the circle's (p, q)."""
    p, q = pq[d.label, 0], pq[d.label, 1]
    num = p * (d.rows[:, :4] @ M) + q * (d.rows[:, 4:] @ B)
    X = p * (d.cb * M[2] + d.sb * M[3]) + q * B[1]
    Y = p * (d.cb * M[0] + d.sb * M[1]) + q * B[0]
    return num, np.hypot(X, Y)


def _errors_weights(D, pq, M, B, cap: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per direction: every match's azimuth error px (as
    :func:`~.radial_circles.circle_residuals`; inf where undefined) and its row weight
    (algebraic → px, times the Huber factor min(1, cap / error))."""
    errs, weights = [], []
    for j, d in enumerate(D):
        num, nrm = _terms(d, pq, M[j], B[j])
        w = d.r_other / np.maximum(nrm, 1e-12 * max(float(nrm.max()), 1e-300))
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.clip(num / nrm, -1.0, 1.0)
        errs.append(np.nan_to_num(d.r_other * np.abs(np.arcsin(s)), nan=np.inf))
        weights.append(w * np.minimum(1.0, cap / np.maximum(np.abs(num) * w, 1e-300)))
    return errs, weights


def _directions(D, pq, W) -> tuple[np.ndarray, np.ndarray]:
    """(M (J, 4), B (J, 2)): each direction's null vector given the cones."""
    M, B = [], []
    for d, w in zip(D, W):
        p, q = pq[d.label, 0], pq[d.label, 1]
        A = np.hstack([d.rows[:, :4] * p[:, None], d.rows[:, 4:] * q[:, None]]) * w[:, None]
        v = np.linalg.svd(A, full_matrices=False)[2][-1]
        M.append(v[:4])
        B.append(v[4:])
    return np.array(M), np.array(B)


def _circles(D, M, B, W, n: int) -> np.ndarray:
    """pq (n, 2): each circle's null vector (unit) over its matches in every direction."""
    S = np.zeros((n, 3))
    for j, (d, w) in enumerate(zip(D, W)):
        a = (d.rows[:, :4] @ M[j]) * w
        b = (d.rows[:, 4:] @ B[j]) * w
        for k, x in enumerate((a * a, a * b, b * b)):
            S[:, k] += np.bincount(d.label, x, minlength=n)
    N = np.stack([np.stack([S[:, 0], S[:, 1]], -1), np.stack([S[:, 1], S[:, 2]], -1)], -2)
    return np.linalg.eigh(N)[1][:, :, 0]


def _truncated(errs: list[np.ndarray], cap: float) -> float:
    e = np.concatenate(errs)
    return float(np.sqrt(np.mean(np.minimum(e, cap) ** 2))) if len(e) else cap


def alternate(D: list[DirectionRows], n: int, pq: np.ndarray, cap: float, iterations: int,
              tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Alternating least squares from cones pq (n, 2), at most ``iterations`` rounds,
    until the truncated RMS changes by less than ``tol`` (relative). Returns
    (pq, M, B, truncated RMS px)."""
    M, B = _directions(D, pq, [np.ones(len(d.label)) for d in D])
    last = np.inf
    for _ in range(iterations):
        errs, W = _errors_weights(D, pq, M, B, cap)
        cost = _truncated(errs, cap)
        if abs(last - cost) <= tol * max(cost, 1e-12):
            break
        last = cost
        pq = _circles(D, M, B, W, n)
        M, B = _directions(D, pq, W)
    return pq, M, B, _truncated(_errors_weights(D, pq, M, B, cap)[0], cap)


def central_fit(D: list[DirectionRows], n: int, starts: list[tuple[str, np.ndarray]],
                cap: float) -> MatchFactor:
    """The rank-1 model fitted briefly (:data:`START_ROUNDS`) from every start (name, θ (n,)
    rad), the best by truncated RMS (px, at ``cap``) then to convergence (:data:`ROUNDS`)."""
    best = None
    for name, theta in starts:
        pq0 = np.column_stack([np.sin(theta), np.cos(theta)])
        pq, _, _, rms = alternate(D, n, pq0, cap, START_ROUNDS)
        if np.isfinite(rms) and (best is None or rms < best[1]):
            best = (pq, rms, name)
    if best is None:
        raise SelfCalibrationError("the central factorisation found no start with finite residuals")
    pq, M, B, rms = alternate(D, n, best[0], cap, ROUNDS)
    name = best[2]
    sig = np.concatenate([pq[None, :, :1] * M[:, None, :], pq[None, :, 1:] * B[:, None, :]], -1)
    theta = oriented_angles(np.mod(np.arctan2(pq[:, 0], pq[:, 1]), np.pi))
    return MatchFactor(theta, pq, M, B, sig, rms, name)



def equidistant_starts(radii_px: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """θ = θ_max r̆ / r̆_n for every field of view of :data:`START_FOV_DEG`."""
    r = np.asarray(radii_px, float)
    return [(f"equidistant {f:.0f}°", np.radians(f) * r / r[-1]) for f in START_FOV_DEG]
