"""Axial cameras: every ray meets one line, the camera axis (docs/algorithms.md §4).

* Two views (docs/algorithms.md §4.2): the line joining Q and P'Q' cuts the axis L, a bilinear
  4×4 tensor F = [L]× [[R', t'], [0, 1]]. For planar grids F reduces to a 3×3
  rank-2 "fundamental matrix" of 7 dof, fewer than the 10 unknowns (4 axis +
  6 pose): two planar views cannot calibrate an axial camera
  (:func:`axial_planar_two_views` refuses with that reason).
* Three views of a 3D target (docs/algorithms.md §4.2–4.3, :func:`axial_3d`): the axis in each
  grid frame from F_01, F_02; the rotations about the axis from F up to the sign
  choices, which the collinearity residual fixes; t3', t3'' linearly.
* Three views of planar grids (docs/algorithms.md §4.4 with its completion,
  :func:`axial_planar`): axis intersections from F_01, F_02; coordinates shifted so
  the axis passes through the origins; the coplanarity form α eliminates one
  coefficient; the reduced tensors give a unique null vector; the unknown
  u = λ t'_3 is the minimiser of six quadratics; then the affine correction and
  the mirror convention (camera on the +z side of grid 0) of the planar
  non-central case.

Synopsis::

    res = axial_planar(Q0, Q1, Q2)     # (P, 3) each, Z = 0; P ≥ 12
    res = axial_3d(Q0, Q1, Q2)         # 3D target; P ≥ 15
    res.axis_point, res.axis_dir, res.R, res.t
"""
from __future__ import annotations

import numpy as np

from core.calib.degeneracy import (DegenerateConfiguration, check_common_points, check_inplane,
                                   null_space_svd, pose_warnings, solve_null_vector)
from core.calib.linear_base import (LinearResult, affine_correction, apply_mirror_convention,
                                    check_planar, common_rows, finish, pose_from_rt)
from core.calib.linear_noncentral import noncentral_planar_design
from core.calib.normalize import Normalization

MIN_PLANAR, MIN_3D = 12, 15
F_VERDICTS = {2: "the rays meet two lines (x-slit or linear pushbroom camera): the axis is "
                 "not unique, and the axial tensors stay ambiguous even with the right one; "
                 "initialise from another model",
              3: "data look central: use the central model"}
TWO_VIEW_REASON = ("two planar views cannot calibrate an axial camera: the 3×3 two-view tensor "
                   "has 7 dof, fewer than the 10 unknowns (4 axis + 6 pose); add a third grid")


def two_view_tensor(Q0, Q1, planar: bool, what: str):
    """Axial two-view tensor F with Q0ᵀ F Q1 = 0 (docs/algorithms.md §4.2).

    Q0, Q1: (P, 3) normalised coordinates. planar → 3×3 on (x, y, 1), rank 2
    enforced; else 4×4 on (x, y, z, 1). Returns (F, singular values, nullity, warnings).
    """
    if planar:
        h0 = np.column_stack([Q0[:, :2], np.ones(len(Q0))])
        h1 = np.column_stack([Q1[:, :2], np.ones(len(Q1))])
    else:
        h0 = np.column_stack([Q0, np.ones(len(Q0))])
        h1 = np.column_stack([Q1, np.ones(len(Q1))])
    n = h0.shape[1]
    A = np.einsum("pj,pk->pjk", h0, h1).reshape(len(h0), n * n)
    f, s, nullity, warns = solve_null_vector(A, what, verdicts=F_VERDICTS)
    F = f.reshape(n, n)
    if planar:
        U, sv, Vt = np.linalg.svd(F)
        F = U @ np.diag([sv[0], sv[1], 0.0]) @ Vt
    return F, s, nullity, warns


def axial_planar_two_views(Q0, Q1):
    """Refuse: two planar views do not determine an axial camera (docs/algorithms.md §4.2).

    Always raises DegenerateConfiguration with the reason (7 dof < 10 unknowns),
    so that callers (GUI, CLI) report it instead of attempting a calibration.
    """
    raise DegenerateConfiguration(f"axial planar, 2 views: {TWO_VIEW_REASON}")


def _axis_intersections(F01, F02, what):
    """Axis ∩ grid planes (2D points a on grid 0, b on grid 1, c on grid 2) from F01, F02."""
    s, Vt = null_space_svd(np.vstack([F01.T, F02.T]))
    ah = Vt[-1]
    bh = np.linalg.svd(F01)[2][-1]
    ch = np.linalg.svd(F02)[2][-1]
    pts = []
    for h, k in ((ah, 0), (bh, 1), (ch, 2)):
        if abs(h[2]) < 1e-9 * np.linalg.norm(h[:2]):
            raise DegenerateConfiguration(
                f"{what}: the camera axis is parallel to grid {k}'s plane; tilt that grid")
        pts.append(h[:2] / h[2])
    return pts


def _quadratic_coeffs(a0, b0, c4, m, kappa, e):
    """The 3 quadratics p(u) = p2 u² + p1 u + p0 of one row block (algorithms.md §4.4 completion).

    m: 3×3 block (j, k ∈ {x, y, 1}); entries (j,k) with j,k < 2 other than e hold the
    modified coefficients A_jk = m_jk - κ_jk m_e; kappa: 2×2 κ = α/α_e; e: eliminated (j, k).
    """
    out = []
    ej, ek = e
    for j in range(2):
        for k in range(2):
            if (j, k) == e:
                continue
            kap = kappa[j, k]
            L1 = (b0[k] * m[j, 2] + a0[j] * m[2, k]
                  - kap * (b0[ek] * m[ej, 2] + a0[ej] * m[2, ek]))
            L0 = a0[j] * m[2, k] - kap * a0[ej] * m[2, ek]
            A = m[j, k]
            out.append([-A, L1 + A * c4, -c4 * L0])
    return np.array(out)


def axial_planar(Q0, Q1, Q2) -> LinearResult:
    """Axial calibration from three views of a planar grid (docs/algorithms.md §4.4, completed).

    Q0, Q1, Q2: (P, 3) target coordinates (Z = 0) at the same P pixels (NaN rows
    dropped); P ≥ 12. Returns a LinearResult(kind="axial") with the axis
    (axis_point on grid 0's plane, unit axis_dir) and the grid poses.
    Raises DegenerateConfiguration (too few pixels, axis parallel to a grid, data
    central (F not unique), nullity > 1).
    """
    what = "axial planar"
    Qs = common_rows([Q0, Q1, Q2], what)
    check_planar(Qs, what, planar=True)
    check_common_points(len(Qs[0]), MIN_PLANAR, what)
    check_inplane(Qs, what)
    norm = Normalization.fit(Qs)
    Qn = norm.apply(Qs)
    F01, _, _, w1 = two_view_tensor(Qn[0], Qn[1], True, what + " (F01)")
    F02, _, _, w2 = two_view_tensor(Qn[0], Qn[2], True, what + " (F02)")
    R, t, axis, s, nullity, warns = _axial_planar_from_tensors(Qn, F01, F02, what)
    warns = w1 + w2 + warns
    R, t, axis, mw = apply_mirror_convention(Qn, R, t, what, axis=axis)
    Rf, tf = norm.unapply_poses(R, t)
    warns += mw + pose_warnings(Rf, tf, planar=True, what=what)
    return finish("axial", "axial_planar", norm, R, t, s, nullity, warns, axis=axis, Qn=Qn)


def _axial_planar_from_tensors(Qn, F01, F02, what):
    """Steps 1–4 of docs/algorithms.md §4.4 and its completion, for two-view tensors F01, F02.

    Qn: the 3 normalised grids. Returns normalised (R (3,3,3), t (3,3), axis (point,
    direction), singular values, nullity, warnings) before the mirror convention.
    """
    warns = []
    a, b, c = _axis_intersections(F01, F02, what)
    sh = [np.array([p[0], p[1], 0.0]) for p in (a, b, c)]
    Qsh = [Q - s_ for Q, s_ in zip(Qn, sh)]
    # coplanarity form α (grids 1, 2) and the eliminated coefficient
    x1, y1, x2, y2 = Qsh[1][:, 0], Qsh[1][:, 1], Qsh[2][:, 0], Qsh[2][:, 1]
    alpha, _, _, wa = solve_null_vector(np.column_stack([x1 * x2, x1 * y2, y1 * x2, y1 * y2]),
                                        what + " (coplanarity form)")
    warns += wa
    alpha = alpha.reshape(2, 2)
    e = np.unravel_index(np.argmax(np.abs(alpha)), (2, 2))
    kappa = alpha / alpha[e]
    D = noncentral_planar_design(*Qsh)
    drop = {5 + 8, 14 + 8, 5 + 3 * e[0] + e[1], 14 + 3 * e[0] + e[1]}
    keep = [i for i in range(23) if i not in drop]
    cr, s, nullity, wt = solve_null_vector(D[:, keep], what)
    warns += wt
    cf = np.zeros(23)
    cf[keep] = cr
    a0, c4, b0 = cf[0:2], cf[2], -cf[3:5]
    blocks = [cf[5:14].reshape(3, 3), cf[14:23].reshape(3, 3)]
    polys = np.vstack([_quadratic_coeffs(a0, b0, c4, m, kappa, e) for m in blocks])
    cost = np.zeros(5)
    for p in polys:
        cost += np.convolve(p, p)
    roots = np.roots(np.polyder(cost))
    scale = max(abs(c4), np.linalg.norm(a0), np.linalg.norm(b0), 1e-300)
    cands = [r.real for r in roots if abs(r.imag) < 1e-6 * scale
             and abs(r.real) > 1e-9 * scale and abs(r.real - c4) > 1e-9 * scale]
    if not cands:
        raise DegenerateConfiguration(f"{what}: the completion has no valid root (u = λ t'_3)")
    u = min(cands, key=lambda r: np.polyval(cost, r))
    Pt1 = np.zeros((3, 3))
    Pt2 = np.zeros((3, 3))
    for r, m in enumerate(blocks):
        Pt1[r, :2] = m[:2, 2] / (u - c4)
        Pt2[r, :2] = -m[2, :2] / u
    Pt1[2] = [a0[0], a0[1], u]
    Pt2[2] = [b0[0], b0[1], u - c4]
    A, _ = affine_correction([Pt1, Pt2], what)
    R, t = [np.eye(3)], [np.zeros(3)]
    for Pt, s_ in ((Pt1, sh[1]), (Pt2, sh[2])):
        Rk, tk = pose_from_rt(A @ Pt)
        R.append(Rk)
        t.append(tk - Rk @ s_ + sh[0])
    R, t = np.array(R), np.array(t)
    axis = (sh[0], A[:, 2] / np.linalg.norm(A[:, 2]))
    return R, t, axis, s, nullity, warns


def _line_from_null(N: np.ndarray):
    """Line spanned by two homogeneous points (columns of N (4, 2)) → (point, unit direction)."""
    p, q = N[:, 0], N[:, 1]
    d = p[3] * q[:3] - q[3] * p[:3]
    w = p[3] * p + q[3] * q
    if abs(w[3]) < 1e-12 or np.linalg.norm(d) < 1e-12:
        raise DegenerateConfiguration("axial 3D: the camera axis is at infinity")
    return w[:3] / w[3], d / np.linalg.norm(d)


def _axis_frame(p, d):
    """4×4 T with Q̃ = U (Q - p) (axis = z axis of the new frame), and U (3,3)."""
    h = np.eye(3)[np.argmin(np.abs(d))]
    u1 = np.cross(d, h)
    u1 /= np.linalg.norm(u1)
    U = np.vstack([u1, np.cross(d, u1), d])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = U, -U @ p
    return T, U


def _rz(th):
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotation_candidates(G):
    """The 4 rotations about / flips of the z axis compatible with the 2×2 block G of F̃."""
    out = []
    th = np.arctan2(-(G[0, 0] + G[1, 1]) / 2, (G[1, 0] - G[0, 1]) / 2)
    out += [_rz(th), _rz(th + np.pi)]
    th = np.arctan2((G[1, 1] - G[0, 0]) / 2, (G[0, 1] + G[1, 0]) / 2)
    flip = np.diag([1.0, -1.0, -1.0])
    out += [_rz(th) @ flip, _rz(th + np.pi) @ flip]
    return out


def axial_3d(Q0, Q1, Q2) -> LinearResult:
    """Axial calibration from three views of a 3D target (docs/algorithms.md §4.2–4.3).

    Q0, Q1, Q2: (P, 3) 3D target coordinates at the same P pixels (NaN rows
    dropped), P ≥ 15. Returns a LinearResult(kind="axial") with the axis through
    axis_point (grid-0 frame) along axis_dir. Raises DegenerateConfiguration.
    """
    what = "axial 3D"
    Qs = common_rows([Q0, Q1, Q2], what)
    check_common_points(len(Qs[0]), MIN_3D, what)
    check_planar(Qs, what, planar=False)
    norm = Normalization.fit(Qs)
    Qn = norm.apply(Qs)
    F01, s, nullity, w1 = two_view_tensor(Qn[0], Qn[1], False, what + " (F01)")
    F02, _, _, w2 = two_view_tensor(Qn[0], Qn[2], False, what + " (F02)")
    warns = w1 + w2
    N0 = null_space_svd(np.vstack([F01.T, F02.T]))[1][-2:].T
    lines = [_line_from_null(N0),
             _line_from_null(np.linalg.svd(F01)[2][-2:].T),
             _line_from_null(np.linalg.svd(F02)[2][-2:].T)]
    frames = [_axis_frame(p, d) for p, d in lines]
    T0 = frames[0][0]
    cands = []
    for F, k in ((F01, 1), (F02, 2)):
        Ft = np.linalg.inv(T0).T @ F @ np.linalg.inv(frames[k][0])
        cands.append(_rotation_candidates(Ft[:2, :2]))
    Qt = [(Q - p) @ T[0][:3, :3].T for Q, (p, _), T in zip(Qn, lines, frames)]
    e3 = np.array([0.0, 0.0, 1.0])
    best = None
    for Ra in cands[0]:
        for Rb in cands[1]:
            a = Qt[1] @ Ra.T - Qt[0]
            b = Qt[2] @ Rb.T - Qt[0]
            M = np.stack([np.cross(e3, b).reshape(-1), np.cross(a, e3).reshape(-1)], 1)
            rhs = -np.cross(a, b).reshape(-1)
            ts, *_ = np.linalg.lstsq(M, rhs, rcond=None)
            res = np.linalg.norm(M @ ts - rhs)
            if best is None or res < best[0]:
                best = (res, Ra, Rb, ts)
    _, Ra, Rb, ts = best
    U0, p0 = frames[0][1], lines[0][0]
    R, t = [np.eye(3)], [np.zeros(3)]
    for Rt, tz, k in ((Ra, ts[0], 1), (Rb, ts[1], 2)):
        Uk, pk = frames[k][1], lines[k][0]
        R.append(U0.T @ Rt @ Uk)
        t.append(U0.T @ (np.array([0.0, 0.0, tz]) - Rt @ Uk @ pk) + p0)
    R, t = np.array(R), np.array(t)
    Rf, tf = norm.unapply_poses(R, t)
    warns += pose_warnings(Rf, tf, planar=False, what=what)
    return finish("axial", "axial_3d", norm, R, t, s, nullity, warns, axis=(p0, lines[0][1]),
                  Qn=Qn)
