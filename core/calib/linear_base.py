"""Shared pieces of the linear (tensor) solvers: the result type, input preparation,
the affine correction of planar solutions and the mirror convention.

Mirror convention (docs/algorithms.md §1): with planar grids only, reflecting the whole
solution through the plane of grid 0 is another exact solution. Raycal picks the
one with **the camera on the +z side of grid 0** (the side the printed face of
the target points to): for central cameras the centre has O_z > 0; for axial and
non-central cameras the point nearest to all rays (the "natural origin" of
docs/algorithms.md §1) has z > 0. The chosen convention is stated in ``LinearResult.warnings``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.calib.degeneracy import DegenerateConfiguration
from core.calib.normalize import Normalization
from core.calib.rays import closest_point_to_lines, fit_axial, fit_central, fit_lines

FIT_WARN = 1e-2     # normalised ray–point RMS above which the data do not fit the model kind
AFFINE_TOL = 1e-8  # relative tolerances of the metric upgrade: parallel grids below
MIRROR = np.diag([1.0, 1.0, -1.0])
MIRROR_NOTE = ("planar grids only: mirror ambiguity resolved by the convention "
               "'camera on the +z side of grid 0'")


@dataclass(frozen=True)
class LinearResult:
    """A linear (minimal-view) calibration.

    kind: "central", "axial" or "noncentral"; method: the solver's name
    (e.g. "noncentral_planar"); R (K,3,3), t (K,3): poses of the K grids given to
    the solver, in the model frame = grid-0 frame (R[0] = I, t[0] = 0), target
    units, ``X = R[k] @ Q + t[k]``; center (3,) for central results, axis_point /
    axis_dir (3,) (unit) for axial ones, else None; singular_values: (n,) of the
    main normalised linear system, descending; nullity: its numerical null-space
    dimension (1 for a unique solution); warnings: one-line notes (docs/algorithms.md §10.4);
    residual_rms: RMS distance (target units) of the common pixels' posed points
    from their rays fitted under this model kind — large when the data do not fit
    the kind ("no solution" of docs/algorithms.md §10.1) or contain outliers.
    """

    kind: str
    method: str
    R: np.ndarray
    t: np.ndarray
    singular_values: np.ndarray
    nullity: int
    warnings: tuple[str, ...] = ()
    center: np.ndarray | None = None
    axis_point: np.ndarray | None = None
    axis_dir: np.ndarray | None = None
    residual_rms: float = float("nan")


def common_rows(Qs: list[np.ndarray], what: str) -> list[np.ndarray]:
    """Keep the rows finite in every array of Qs (each (P,3)); check shapes."""
    Qs = [np.asarray(Q, float) for Q in Qs]
    P = len(Qs[0])
    for Q in Qs:
        if Q.ndim != 2 or Q.shape[1] != 3 or len(Q) != P:
            raise ValueError(
                f"{what}: every grid's coordinates must be (P, 3) over the same pixels")
    ok = np.ones(P, bool)
    for Q in Qs:
        ok &= np.isfinite(Q).all(axis=1)
    return [Q[ok] for Q in Qs]


def check_planar(Qs: list[np.ndarray], what: str, planar: bool) -> None:
    """Raise ValueError when planar input has Z ≠ 0, or 3D input is planar."""
    for k, Q in enumerate(Qs):
        scale = 1.0 + (np.abs(Q).max() if Q.size else 0.0)
        flat = Q.size == 0 or np.abs(Q[:, 2]).max() <= 1e-9 * scale
        if planar and not flat:
            raise ValueError(f"{what}: grid {k} is not planar (Z ≠ 0); use the 3D-target solver")
        if not planar:
            # a 3D target must not be (nearly) a plane in its own frame
            c = Q - Q.mean(0)
            s = np.linalg.svd(c, compute_uv=False) if len(Q) >= 3 else np.zeros(3)
            if s[0] == 0 or s[-1] < 1e-6 * s[0]:
                raise DegenerateConfiguration(
                    f"{what}: grid {k}'s points are coplanar; use the planar-target solver")


def affine_correction(Pt: list[np.ndarray], what: str):
    """Metric upgrade of planar solutions known up to an affine map (algorithms.md §2.3 step 4).

    Pt: list of 3×3 matrices P̃ = [r1 r2 t] (columns) of the grids other than grid 0,
    true ones being A P̃ with A = [[1,0,α1],[0,1,α2],[0,0,σ]]. Orthonormality of
    the first two columns gives 3 equations per grid in (α1, α2, s33 = α1²+α2²+σ²).
    Returns (A with σ > 0, residual of the orthonormality fit).
    """
    for k, P in enumerate(Pt, start=1):
        # row 3 of P̃ is λ (R_31, R_32, t_3): a grid parallel to grid 0 has R_31 = R_32 = 0
        if np.linalg.norm(P[2, :2]) < AFFINE_TOL * np.linalg.norm(P[2]):
            raise DegenerateConfiguration(
                f"{what}: grid {k} is parallel to grid 0 (e.g. pure translation): the scale "
                "along the grid normal is not determined by collinearity "
                "(docs/algorithms.md §10.2); tilt the grids differently")
    rows, rhs = [], []
    for P in Pt:
        for g, h, v in ((0, 0, 1.0), (1, 1, 1.0), (0, 1, 0.0)):
            p, q = P[:, g], P[:, h]
            rows.append([p[0] * q[2] + p[2] * q[0], p[1] * q[2] + p[2] * q[1], p[2] * q[2]])
            rhs.append(v - p[0] * q[0] - p[1] * q[1])
    M = np.array(rows)
    Me = M / (np.linalg.norm(M, axis=1, keepdims=True) + 1e-300)
    Me = Me / (np.linalg.norm(Me, axis=0, keepdims=True) + 1e-300)
    sv = np.linalg.svd(Me, compute_uv=False)
    if sv[-1] < AFFINE_TOL * sv[0]:
        raise DegenerateConfiguration(
            f"{what}: the grids other than grid 0 are parallel to each other: the scale along "
            "their normal is not determined by collinearity (docs/algorithms.md §10.2); tilt them "
            "differently")
    sol, *_ = np.linalg.lstsq(M, np.array(rhs), rcond=None)
    a1, a2, s33 = sol
    sig2 = s33 - a1 ** 2 - a2 ** 2
    if not np.isfinite(sig2) or sig2 <= 0:
        raise DegenerateConfiguration(
            f"{what}: the metric upgrade failed (σ² = {sig2:.3g} ≤ 0): inconsistent or "
            "degenerate data")
    A = np.array([[1.0, 0.0, a1], [0.0, 1.0, a2], [0.0, 0.0, np.sqrt(sig2)]])
    return A, float(np.linalg.norm(M @ sol - np.array(rhs)))


def pose_from_rt(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3×3 [r1 r2 t] (approximately orthonormal r1, r2) → (R (3,3) in SO(3), t (3,))."""
    U, _, Vt = np.linalg.svd(P[:, :2], full_matrices=False)
    r12 = U @ Vt
    R = np.column_stack([r12[:, 0], r12[:, 1], np.cross(r12[:, 0], r12[:, 1])])
    return R, P[:, 2].copy()


def project_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation to a 3×3 matrix (SVD, with det = +1)."""
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def mirror_poses(R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mirrored solution through grid 0's plane: R → M R M, t → M t (M = diag(1,1,-1))."""
    return MIRROR @ R @ MIRROR, t @ MIRROR


def rays_reference_point(Qs: list[np.ndarray], R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Point nearest to the lines through each pixel's posed points (Qs: K arrays (P,3))."""
    X = np.stack([Q @ R[k].T + t[k] for k, Q in enumerate(Qs)], axis=1)
    o, d, _ = fit_lines(X, ref=np.full(3, np.nan))
    return closest_point_to_lines(o, d)


def apply_mirror_convention(Qs, R, t, what: str, axis=None):
    """Choose the mirror solution with the camera on the +z side of grid 0 (non-central, axial).

    Qs: K normalised grids (P,3); R, t: (K,3,3), (K,3) normalised poses; axis:
    optional (point, direction) to mirror with them. Returns (R, t, axis, warnings).
    """
    ref = rays_reference_point(Qs, R, t)
    warns = [MIRROR_NOTE]
    if not np.all(np.isfinite(ref)):
        warns.append(f"{what}: rays nearly parallel, the mirror convention could not be checked")
        return R, t, axis, warns
    if ref[2] < 0:
        R, t = mirror_poses(R, t)
        if axis is not None:
            axis = (axis[0] @ MIRROR, axis[1] @ MIRROR)
    if abs(ref[2]) < 0.05 * np.linalg.norm(ref - np.mean([Q.mean(0) for Q in Qs], 0)):
        warns.append(f"{what}: the camera side of grid 0 is poorly defined (rays meet near the "
                     "grid plane); the mirrored solution is nearly as plausible")
    return R, t, axis, warns


def pixel_residuals(kind: str, Qs, R, t, center=None, axis=None) -> np.ndarray:
    """Per-pixel ray–point distance (P,): the largest distance of a pixel's posed points
    from its ray fitted under ``kind`` (Qs: K arrays (P,3); R, t: (K,3,3), (K,3))."""
    X = np.stack([Q @ R[k].T + t[k] for k, Q in enumerate(Qs)], axis=1)      # (P, K, 3)
    if kind == "central":
        d, _ = fit_central(X, center)
        o = np.broadcast_to(center, d.shape)
    elif kind == "axial":
        o, d, _ = fit_axial(X, axis[0], axis[1])
    else:
        o, d, _ = fit_lines(X, ref=np.full(3, np.nan))
    w = X - o[:, None, :]
    r = w - np.einsum("pki,pi->pk", w, d)[..., None] * d[:, None, :]
    return np.linalg.norm(r, axis=-1).max(axis=1)


def finish(kind, method, norm: Normalization, Rn, tn, s, nullity, warns, center=None,
           axis=None, Qn=None) -> LinearResult:
    """Undo the normalisation and pack a LinearResult (center/axis in normalised frame).

    Qn: the normalised grids (for residual_rms and the fit-quality warning).
    """
    warns = list(warns)
    rms = float("nan")
    if Qn is not None:
        posed = np.isfinite(np.asarray(tn)).all(1)
        if posed.sum() >= 2:
            Qp = [Q for Q, ok in zip(Qn, posed) if ok]
            rows = np.isfinite(np.stack(Qp)).all(axis=(0, 2))
            r = pixel_residuals(kind, [Q[rows] for Q in Qp], np.asarray(Rn)[posed],
                                np.asarray(tn)[posed], center, axis)
            rel = float(np.sqrt(np.mean(r ** 2))) if len(r) else float("nan")
            rms = rel * norm.scale
            if rel > FIT_WARN:
                warns.append(f"{method}: the data fit the {kind} model poorly (ray–point RMS "
                             f"{100 * rel / np.sqrt(2):.2g}% of the grid size): wrong model kind "
                             "or outliers")
    Rn, tn = np.asarray(Rn, float), np.asarray(tn, float)
    R, t = norm.unapply_poses(Rn, tn)
    t[0] = 0.0
    R[0] = np.eye(3)
    c = None if center is None else norm.unapply_point(center)
    ap = ad = None
    if axis is not None:
        ap = norm.unapply_point(axis[0])
        ad = axis[1] / np.linalg.norm(axis[1])
    return LinearResult(kind, method, R, t, np.asarray(s), int(nullity), tuple(warns), c, ap, ad,
                        rms)
