"""Central cameras from planar grids (≥ 3 views) and a 3D target (2 views) (docs/algorithms.md §3).

Planar grids (docs/algorithms.md §3.3, the exact reformulation): the bifocal tensors of the
thesis are the rows of the plane-to-plane homography H_0y that carries grid-y
coordinates to grid-0 coordinates by central projection through the centre O.
In the grid-0 frame this is a virtual pinhole with focal length O_z, principal
point (O_x, O_y), square pixels, zero skew:

    H_0y ~ K_v R_v [r1  r2  t - O],   K_v = [[O_z, 0, O_x], [0, O_z, O_y], [0, 0, 1]],
    R_v = diag(1, 1, -1),

so central generic calibration with planar grids is plane-based (Zhang /
Sturm–Maybank) calibration with 3 intrinsic unknowns, solved through the image of
the absolute conic ω. Mirror convention: O_z > 0 (camera on the +z side of grid 0).
Side ambiguity of each grid: the "same half-ray" rule (X^y - O)·(X^0 - O) > 0.

Synopsis::

    res = central_planar([Q0, Q1, Q2, ...])   # (P, 3) each, NaN where a grid does not see p
    res.center, res.R, res.t
    res = central_3d(Q0, Q1)                  # two views of a 3D target (docs/algorithms.md §3.2)
"""
from __future__ import annotations

import cv2
import numpy as np

from core.calib.degeneracy import (DegenerateConfiguration, check_common_points, inplane_motion,
                                   null_space_svd, numerical_nullity, pose_warnings,
                                   solve_null_vector)
from core.calib.linear_base import (MIRROR_NOTE, LinearResult, check_planar, common_rows,
                                    finish, pose_from_rt, project_so3)
from core.calib.normalize import Normalization

RV = np.diag([1.0, 1.0, -1.0])
MIN_H, MIN_3D = 4, 10
PARALLEL_TOL = 1e-6


def virtual_K(O: np.ndarray) -> np.ndarray:
    """K_v (3,3) of the virtual pinhole (algorithms.md §3.3) for the centre O (3,), grid-0 frame."""
    return np.array([[O[2], 0.0, O[0]], [0.0, O[2], O[1]], [0.0, 0.0, 1.0]])


def omega_rows(H: np.ndarray) -> np.ndarray:
    """The 2 equations (2, 4) in (w1..w4) of ω = [[w1,0,w2],[0,w1,w3],[w2,w3,w4]] given by H."""
    def row(g, h):
        return np.array([g[0] * h[0] + g[1] * h[1], g[0] * h[2] + g[2] * h[0],
                         g[1] * h[2] + g[2] * h[1], g[2] * h[2]])
    h1, h2 = H[:, 0], H[:, 1]
    return np.vstack([row(h1, h2), row(h1, h1) - row(h2, h2)])


def homography(src: np.ndarray, dst: np.ndarray, threshold: float | None = None):
    """Plane-to-plane homography src (N,2) → dst (N,2), normalised DLT (OpenCV).

    threshold: RANSAC reprojection threshold in dst units, or None for all points.
    Returns (H (3,3) with ‖H‖_F = 1, inlier mask (N,) bool).
    """
    inl = np.ones(len(src), bool)
    if threshold is not None:
        H, mask = cv2.findHomography(src.astype(np.float64), dst.astype(np.float64), cv2.RANSAC,
                                     threshold)
        if H is None:
            raise DegenerateConfiguration(
                "homography estimation failed (collinear or too few points)")
        inl = mask.ravel().astype(bool)
    return dlt_homography(src[inl], dst[inl]), inl


def dlt_homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Normalised DLT homography src (N,2) → dst (N,2), N ≥ 4, ‖H‖_F = 1 (SVD null vector)."""
    def cond(p):
        c = p.mean(0)
        s = np.sqrt(2.0) / (np.sqrt(np.mean(np.sum((p - c) ** 2, 1))) + 1e-300)
        return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])
    Ts, Td = cond(src), cond(dst)
    a = src @ Ts[:2, :2].T + Ts[:2, 2]
    b = dst @ Td[:2, :2].T + Td[:2, 2]
    n = len(a)
    o, z = np.ones(n), np.zeros((n, 3))
    ah = np.column_stack([a, o])
    A = np.vstack([np.hstack([ah, z, -b[:, :1] * ah]), np.hstack([z, ah, -b[:, 1:] * ah])])
    s, Vt = null_space_svd(A)
    if numerical_nullity(s)[0] > 1:
        raise DegenerateConfiguration("homography estimation failed (collinear or too few points)")
    H = np.linalg.inv(Td) @ Vt[-1].reshape(3, 3) @ Ts
    return H / np.linalg.norm(H)


def _centre_from_omega(w: np.ndarray, what: str) -> np.ndarray:
    """The centre O (3,) encoded by the ω null vector w (4,) (docs/algorithms.md §3.3), O_z > 0
    (the mirror convention). Raises DegenerateConfiguration when it is not real."""
    if w[0] < 0:
        w = -w
    if abs(w[0]) < 1e-12:
        raise DegenerateConfiguration(f"{what}: ω is degenerate (w1 = 0): grids nearly parallel")
    O1, O2 = -w[1] / w[0], -w[2] / w[0]
    O3sq = w[3] / w[0] - O1 ** 2 - O2 ** 2
    if O3sq <= 0:
        raise DegenerateConfiguration(
            f"{what}: no real centre (O_z² = {O3sq:.3g} ≤ 0): data not central or degenerate poses")
    return np.array([O1, O2, np.sqrt(O3sq)])


def central_planar(Qs: list[np.ndarray], threshold: float | None = None) -> LinearResult:
    """Central calibration from m ≥ 3 views of a planar grid (docs/algorithms.md §3.3).

    Qs: list of m arrays (P, 3), the target coordinates (Z = 0) grid k shows at
    pixel p, NaN where grid k does not see p. Grid 0 is the reference; each grid y
    sharing ≥ 4 pixels with it gives H_0y; grids parallel to grid 0 give no
    constraint. threshold: optional RANSAC threshold (target units) for the
    homographies. Grids sharing fewer than 4 pixels with grid 0 get NaN poses (and
    a warning): add them by pose estimation.
    Returns a LinearResult(kind="central", center=O). Raises DegenerateConfiguration
    when fewer than 2 grids constrain ω, or the ω system has nullity > 1.
    """
    what = "central planar"
    Qs = [np.asarray(Q, float) for Q in Qs]
    if len(Qs) < 3:
        raise DegenerateConfiguration(
            f"{what}: {len(Qs)} grids given, at least 3 needed (two planar views fix only 2 of "
            "the 3 intrinsics, as in plane-based calibration)")
    for Q in Qs:
        ok = np.isfinite(Q).all(1)
        check_planar([Q[ok]], what, planar=True)
    norm = Normalization.fit(Qs)
    Qn = norm.apply(Qs)
    sc = norm.scale
    seen = [np.isfinite(Q).all(1) for Q in Qn]
    warns, Hs, rows = [], {}, []
    for y in range(1, len(Qn)):
        both = seen[0] & seen[y]
        if both.sum() < MIN_H:
            warns.append(f"{what}: grid {y} shares {int(both.sum())} pixels with grid 0 "
                         "(< 4): not posed, add it by pose estimation")
            continue
        if inplane_motion(Qn[0][both], Qn[y][both]):
            raise DegenerateConfiguration(
                f"{what}: grid {y} is grid 0 moved within its own plane: identical 3D points "
                "give no constraint")
        H, inl = homography(Qn[y][both, :2], Qn[0][both, :2],
                            None if threshold is None else threshold / sc)
        Hs[y] = H
        if np.linalg.norm(H[2, :2]) < PARALLEL_TOL * abs(H[2, 2]):
            warns.append(f"{what}: grid {y} is parallel to grid 0: no constraint on the centre")
            continue
        rows.append(omega_rows(H))
    if len(rows) < 2:
        raise DegenerateConfiguration(
            f"{what}: only {len(rows)} grid(s) not parallel to grid 0 share pixels with it; "
            "at least 2 are needed (parallel grids are degenerate, as in plane-based calibration)")
    A = np.vstack(rows)
    A = A / np.linalg.norm(A, axis=1, keepdims=True)
    w, s, nullity, w_warns = solve_null_vector(A, what)
    warns += w_warns
    O = _centre_from_omega(w, what)
    warns.append(MIRROR_NOTE)
    Minv = np.linalg.inv(virtual_K(O) @ RV)
    K = len(Qn)
    R = np.full((K, 3, 3), np.nan)
    t = np.full((K, 3), np.nan)
    R[0], t[0] = np.eye(3), np.zeros(3)
    for y, H in Hs.items():
        B = Minv @ H
        B = B * 2.0 / (np.linalg.norm(B[:, 0]) + np.linalg.norm(B[:, 1]))
        both = seen[0] & seen[y]
        q = np.column_stack([Qn[y][both, :2], np.ones(both.sum())])
        Xy = q @ B.T                                  # X^y - O
        X0 = Qn[0][both] - O
        if np.sum(np.einsum("pi,pi->p", Xy, X0) > 0) < 0.5 * both.sum():
            B = -B                                    # same half-ray rule
        R[y], tt = pose_from_rt(B)
        t[y] = tt + O
    if O[2] < 0.1 * np.sqrt(2.0):
        warns.append(f"{what}: the reference grid is seen at a grazing angle (centre close to "
                     "its plane): ill-conditioned, choose another reference grid")
    posed = np.isfinite(t).all(1)
    Rf, tf = norm.unapply_poses(R, t)
    warns += pose_warnings(Rf[posed], tf[posed], planar=True, what=what)
    return finish("central", "central_planar", norm, R, t, s, nullity, warns, center=O, Qn=Qn)


def central_3d_design(Q0, Q1) -> np.ndarray:
    """Design matrix (2P, 20) of the two-view central 3D tensors V and W (docs/algorithms.md §3.2).

    Unknowns: [R'_3·, t'3-O3 | -R'_2·, O2-t'2, O3R'_2·-O2R'_3·, O3t'2-O2t'3 |
    -R'_1·, O1-t'1, O3R'_1·-O1R'_3·, O3t'1-O1t'3].
    """
    H1 = np.column_stack([Q1, np.ones(len(Q1))])
    x, y, z = Q0[:, 0:1], Q0[:, 1:2], Q0[:, 2:3]
    one = np.ones_like(x)
    Z = np.zeros_like(H1)
    V = np.hstack([y * H1, z * H1, one * H1, Z, Z])
    W = np.hstack([x * H1, Z, Z, z * H1, one * H1])
    return np.vstack([V, W])


def central_3d(Q0, Q1) -> LinearResult:
    """Central calibration from two views of a 3D target (docs/algorithms.md §3.2).

    Q0, Q1: (P, 3) 3D target coordinates seen at the same P pixels (NaN rows
    dropped), P ≥ 10. R' from the joint null vector (sign by det R' = +1); the
    centre O by least squares from the six Q4Q'_j coefficients (the robust route of
    docs/algorithms.md §3.2);
    t' from the Q_aQ'_4 coefficients.
    Returns a LinearResult(kind="central", center=O); raises DegenerateConfiguration.
    """
    what = "central 3D"
    Qs = common_rows([Q0, Q1], what)
    check_common_points(len(Qs[0]), MIN_3D, what)
    check_planar(Qs, what, planar=False)
    norm = Normalization.fit(Qs)
    Qn = norm.apply(Qs)
    c, s, nullity, warns = solve_null_vector(central_3d_design(*Qn), what)
    sh, v, w = c[0:4], c[4:12], c[12:20]
    R1 = np.vstack([-w[0:3], -v[0:3], sh[0:3]])
    lam = np.mean(np.linalg.norm(R1, axis=1))
    if np.linalg.det(R1) < 0:
        lam = -lam
    Rp = project_so3(R1 / lam)
    v, w, sh = v / lam, w / lam, sh / lam
    M = np.vstack([np.column_stack([np.zeros(3), -Rp[2], Rp[1]]),
                   np.column_stack([-Rp[2], np.zeros(3), Rp[0]])])
    O, *_ = np.linalg.lstsq(M, np.concatenate([v[4:7], w[4:7]]), rcond=None)
    tp = np.array([O[0] - w[3], O[1] - v[3], sh[3] + O[2]])
    X1 = Qn[1] @ Rp.T + tp
    same = np.einsum("pi,pi->p", X1 - O, Qn[0] - O) > 0
    if same.mean() < 0.5:
        warns.append(f"{what}: most pixels see their two points on opposite half-rays: "
                     "data may not be central")
    R = np.array([np.eye(3), Rp])
    t = np.array([np.zeros(3), tp])
    Rf, tf = norm.unapply_poses(R, t)
    warns += pose_warnings(Rf, tf, planar=False, what=what)
    return finish("central", "central_3d", norm, R, t, s, nullity, warns, center=O, Qn=Qn)
