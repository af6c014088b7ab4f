"""Degenerate configurations of the linear calibration steps (docs/algorithms.md §2.4, §10).

A linear solver either returns a result (possibly with warnings in
``LinearResult.warnings``) or raises :class:`DegenerateConfiguration` with a
one-line reason; it never returns a silent wrong answer (docs/algorithms.md §10.4).

Synopsis::

    check_common_points(P, 11, "non-central planar")       # raises when P < 11
    nullity, gap = numerical_nullity(s)                     # singular values, descending
    warns = pose_warnings(R, t, planar=True)                # parallel grids, pure motions
"""
from __future__ import annotations

import numpy as np

from core.errors import RaycalError

NULLITY_TOL = 1e-8          # singular value / largest one below which a direction is null
GAP_WARN = 0.2              # smallest / second-smallest singular value above which the gap is small
PARALLEL_DEG = 3.0          # grid normals closer than this (degrees) are "nearly parallel"
PURE_ROTATION_DEG = 1.0     # all relative rotations below this: "pure translation"


class DegenerateConfiguration(RaycalError):
    """The data cannot determine the requested linear solution (one-line reason)."""


def check_common_points(n: int, minimum: int, what: str) -> None:
    """Raise when ``n`` common pixels are fewer than the ``minimum`` the solver ``what`` needs."""
    if n < minimum:
        raise DegenerateConfiguration(
            f"{what}: {n} pixels common to the grids, at least {minimum} needed")


def numerical_nullity(s: np.ndarray, tol: float = NULLITY_TOL) -> tuple[int, float]:
    """Null-space dimension of a matrix from its singular values.

    s: (n,) singular values in descending order, padded with zeros when the matrix
    has fewer rows than columns (as :func:`null_space_svd` returns them).
    Returns (nullity, gap): nullity = number of values ≤ tol·s[0];
    gap = s[-1] / s[-2], close to 0 when the smallest direction is well separated.
    """
    s = np.asarray(s, float)
    if s.size == 0 or s[0] <= 0:
        return int(s.size), 1.0
    nullity = int(np.sum(s <= tol * s[0]))
    gap = float(s[-1] / s[-2]) if s.size > 1 and s[-2] > 0 else 1.0
    return nullity, gap


def null_space_svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Right singular vectors and singular values of A (m, n), padded to n values.

    Returns (s (n,) descending, Vt (n, n)); the last row of Vt is the least-squares
    null vector of A.
    """
    n = A.shape[1]
    _, s, Vt = np.linalg.svd(A, full_matrices=A.shape[0] < n)
    if s.size < n:
        s = np.concatenate([s, np.zeros(n - s.size)])
    return s, Vt


def solve_null_vector(A: np.ndarray, what: str, expected_nullity: int = 1,
                      verdicts: dict[int, str] | None = None, equilibrate: bool = True):
    """Null vector of the design matrix A (m, n), with the nullity check (algorithms.md §10.4 (5)).

    equilibrate: scale the columns of A to unit norm first (a diagonal change of
    unknowns; the null vector is mapped back), which keeps the numerical rank
    meaningful when the data terms differ in magnitude.
    Returns (c (n,) unit, s (n,), nullity, warnings). Raises DegenerateConfiguration
    when the numerical nullity exceeds ``expected_nullity``; ``verdicts`` maps a
    nullity to the reading of docs/algorithms.md §5.7 / §10.1 quoted in the reason
    (e.g. {8: "data look central"}).
    """
    if not np.all(np.isfinite(A)):
        raise DegenerateConfiguration(f"{what}: non-finite coordinates in the input")
    D = np.ones(A.shape[1])
    if equilibrate:
        nrm = np.linalg.norm(A, axis=0)
        D = np.where(nrm > 0, 1.0 / np.where(nrm > 0, nrm, 1.0), 1.0)
    s, Vt = null_space_svd(A * D)
    nullity, gap = numerical_nullity(s)
    if nullity > expected_nullity:
        reading = (verdicts or {}).get(nullity)
        reason = reading or ("degenerate data: data look central/axial, or the grid motion is "
                             "degenerate (parallel grids, pure translation or rotation)")
        raise DegenerateConfiguration(
            f"{what}: the linear system has nullity {nullity} > {expected_nullity}: {reason}")
    warns = []
    if expected_nullity == 1 and gap > GAP_WARN:
        warns.append(f"{what}: small singular-value gap (smallest/next = {gap:.2g}): data may "
                     "look central/axial or the grids poorly placed; consider a simpler model")
    c = Vt[-1] * D
    return c / np.linalg.norm(c), s, nullity, warns


def inplane_motion(Q0: np.ndarray, Qk: np.ndarray, tol: float = 1e-6) -> bool:
    """True when planar grid k shows, pixel for pixel, grid 0 moved within its own plane.

    Q0, Qk: (P, 3) planar target coordinates (Z = 0) of the same pixels. A rigid 2D
    motion maps one onto the other exactly: the two grids give identical 3D points
    (docs/algorithms.md §2.4), hence no constraint. tol is relative to the grid extent.
    """
    a, b = Q0[:, :2], Qk[:, :2]
    ca, cb = a.mean(0), b.mean(0)
    H = (a - ca).T @ (b - cb)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    Rm = Vt.T @ D @ U.T
    res = (a - ca) @ Rm.T - (b - cb)
    scale = np.sqrt(np.mean(np.sum((a - ca) ** 2, 1))) + 1e-300
    return float(np.sqrt(np.mean(np.sum(res ** 2, 1)))) < tol * scale


def check_inplane(Qs: list[np.ndarray], what: str) -> None:
    """Raise when a planar grid is another one moved within its plane (algorithms.md §10.4 (2))."""
    for i in range(len(Qs)):
        for j in range(i + 1, len(Qs)):
            if inplane_motion(Qs[i], Qs[j]):
                raise DegenerateConfiguration(
                    f"{what}: grid {j} is grid {i} translated/rotated within its own plane: "
                    "identical 3D points give no constraint")


def rotation_angle_deg(R: np.ndarray) -> float:
    """Rotation angle of R (3, 3) in degrees."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.degrees(np.arccos(c)))


def pose_warnings(R: np.ndarray, t: np.ndarray, planar: bool, what: str = "") -> list[str]:
    """Warnings of docs/algorithms.md §10.4 (1), (6), (7) read off recovered grid poses.

    R (K, 3, 3), t (K, 3): poses in the grid-0 frame. planar: the targets are planar.
    Flags nearly parallel planar grids, pure translations and pure rotations about
    one point.
    """
    pre = f"{what}: " if what else ""
    warns = []
    K = len(R)
    if planar:
        n = R[:, :, 2]
        for i in range(K):
            for j in range(i + 1, K):
                ang = np.degrees(np.arccos(np.clip(abs(n[i] @ n[j]), 0, 1)))
                if ang < PARALLEL_DEG:
                    warns.append(f"{pre}grids {i} and {j} are nearly parallel ({ang:.2g}°): "
                                 "poorly constrained, as in plane-based calibration")
    rel = [rotation_angle_deg(R[0].T @ R[k]) for k in range(1, K)]
    if K > 1 and max(rel) < PURE_ROTATION_DEG:
        warns.append(f"{pre}only pure translations between grids"
                     + (": the scale along the grid normal is poorly determined" if planar else ""))
    if K > 2:
        # pure rotation about a common point c: t_k = (I - R_k) c for every k
        A = np.concatenate([np.eye(3) - R[k] for k in range(K)])
        b = np.concatenate([t[k] for k in range(K)])
        c, *_ = np.linalg.lstsq(A, b, rcond=None)
        res = np.linalg.norm(A @ c - b)
        spread = np.linalg.norm(t - t.mean(0)) + 1e-300
        if res < 1e-3 * spread and max(rel) >= PURE_ROTATION_DEG:
            warns.append(f"{pre}the grids only rotate about one point: use a restricted-motion "
                         "algorithm (docs/algorithms.md §10.2)")
    return warns
