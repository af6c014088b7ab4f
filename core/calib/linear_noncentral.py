"""Non-central cameras from three views of a calibration object (docs/algorithms.md §2).

A pixel sees Q on grid 0, Q' on grid 1 and Q'' on grid 2; mapped into the model
frame they are collinear. The vanishing 3×3 minors of the 4×3 matrix
[Q, P'Q', P''Q''] are trilinear in the data; their coefficients (the coupled
variables) are estimated linearly as one SVD null vector, the grid motions are
read off them, and the rays are then fitted to the posed points (core.calib.rays).

Synopsis::

    res = noncentral_planar(Q0, Q1, Q2)     # (P, 3) each, Z = 0, same pixels; P ≥ 11
    res = noncentral_3d(Q0, Q1, Q2)         # 3D target; P ≥ 27
    res.R, res.t                            # (3,3,3), (3,3): grid poses in the grid-0 frame

Both raise core.calib.degeneracy.DegenerateConfiguration on degenerate data
(too few pixels, in-plane motion, nullity > 1: "data look central / axial").
"""
from __future__ import annotations

import numpy as np

from core.calib.degeneracy import (check_common_points, check_inplane, pose_warnings,
                                   solve_null_vector)
from core.calib.linear_base import (LinearResult, affine_correction, apply_mirror_convention,
                                    check_planar, common_rows, finish, pose_from_rt, project_so3)
from core.calib.normalize import Normalization

# nullities of the joint systems on special data (docs/algorithms.md §5.7; the same for the joint
# 53-column V,W system of a 3D target, measured)
PLANAR_VERDICTS = {3: "data look axial (or a two-camera rig): use the axial model",
                   8: "data look central: use the central model"}
MIN_PLANAR, MIN_3D = 11, 27


def _planar_blocks(Q0, Q1, Q2):
    """Data blocks (P,5), (P,9) and the grid-0 coordinates x, y of the planar tensors."""
    x, y = Q0[:, 0], Q0[:, 1]
    q1 = np.column_stack([Q1[:, 0], Q1[:, 1], np.ones(len(Q1))])
    q2 = np.column_stack([Q2[:, 0], Q2[:, 1], np.ones(len(Q2))])
    s5 = np.column_stack([q1[:, 0], q1[:, 1], np.ones(len(Q1)), q2[:, 0], q2[:, 1]])
    kr = np.einsum("pj,pk->pjk", q1, q2).reshape(-1, 9)
    return x, y, s5, kr


def noncentral_planar_design(Q0, Q1, Q2, which: str = "joint") -> np.ndarray:
    """Design matrix of the planar non-central tensors (docs/algorithms.md §2.3).

    Q0, Q1, Q2: (P, 3) planar coordinates (normalised) of the same pixels.
    which: "joint" → the stacked T1, T2, T4 system, (3P, 23), unknowns
    [R'31, R'32, t'3-t''3, -R''31, -R''32, m13 (3×3, j,k ∈ {1,2,4}), m23 (3×3)];
    "T1" → the single 14-column tensor M_23 (P, 14), unknowns [5 shared, m23].
    """
    x, y, s5, kr = _planar_blocks(Q0, Q1, Q2)
    z9 = np.zeros_like(kr)
    T1 = np.hstack([y[:, None] * s5, z9, kr])
    if which == "T1":
        return np.hstack([y[:, None] * s5, kr])
    T2 = np.hstack([x[:, None] * s5, kr, z9])
    T4 = np.hstack([np.zeros_like(s5), -y[:, None] * kr, x[:, None] * kr])
    return np.vstack([T1, T2, T4])


def _solve_xy(m: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Minimum-norm (x, y) (3,), (3,) of m_jk = x_j b_k - a_j y_k (9 equations, rank 5)."""
    M = np.zeros((9, 6))
    for j in range(3):
        for k in range(3):
            M[3 * j + k, j] = b[k]
            M[3 * j + k, 3 + k] = -a[j]
    sol, *_ = np.linalg.lstsq(M, m.reshape(9), rcond=None)
    return sol[:3], sol[3:]


def extract_planar(c: np.ndarray, what: str):
    """Motions of grids 1, 2 from the joint null vector c (23,) (docs/algorithms.md §2.3, reformed).

    Returns the normalised poses (R (3,3,3), t (3,3)) with σ > 0 (mirror not yet fixed)
    and the affine matrix A.
    """
    a0, c4, b0 = c[0:2], c[2], -c[3:5]
    m = [c[5:14].reshape(3, 3), c[14:23].reshape(3, 3)]
    rows, rhs = [], []
    for mr in m:
        U, _, Vt = np.linalg.svd(mr)
        n, nn = U[:, -1], Vt[-1]
        rows += [n[2], nn[2]]
        rhs += [-(n[:2] @ a0), -(nn[:2] @ b0) + nn[2] * c4]
    rows, rhs = np.array(rows), np.array(rhs)
    u = float(rows @ rhs / (rows @ rows))
    a = np.array([a0[0], a0[1], u])
    b = np.array([b0[0], b0[1], u - c4])
    xs, ys = zip(*(_solve_xy(mr, a, b) for mr in m))
    Pt1 = np.vstack([xs[0], xs[1], a])
    Pt2 = np.vstack([ys[0], ys[1], b])
    A, _ = affine_correction([Pt1, Pt2], what)
    R = [np.eye(3)]
    t = [np.zeros(3)]
    for Pt in (Pt1, Pt2):
        Rk, tk = pose_from_rt(A @ Pt)
        R.append(Rk)
        t.append(tk)
    return np.array(R), np.array(t), A


def noncentral_planar(Q0, Q1, Q2) -> LinearResult:
    """Non-central calibration from three views of a planar grid (docs/algorithms.md §2.3).

    Q0, Q1, Q2: (P, 3) target coordinates (Z = 0) that grids 0, 1, 2 show at the
    same P pixels (rows with NaN are dropped); P ≥ 11, hundreds in practice.
    Stacks T1, T2, T4 into one 23-column system (common scale), takes its null
    vector, removes the affine ambiguity by orthonormality and fixes the mirror
    ambiguity by the camera-on-+z convention (core.calib.linear_base).
    Returns a LinearResult(kind="noncentral") with the poses of the 3 grids.
    Raises DegenerateConfiguration (too few pixels, in-plane motion, nullity > 1).
    """
    what = "non-central planar"
    Qs = common_rows([Q0, Q1, Q2], what)
    check_planar(Qs, what, planar=True)
    check_common_points(len(Qs[0]), MIN_PLANAR, what)
    check_inplane(Qs, what)
    norm = Normalization.fit(Qs)
    Qn = norm.apply(Qs)
    A = noncentral_planar_design(*Qn)
    c, s, nullity, warns = solve_null_vector(A, what, verdicts=PLANAR_VERDICTS)
    R, t, _ = extract_planar(c, what)
    R, t, _, mw = apply_mirror_convention(Qn, R, t, what)
    Rf, tf = norm.unapply_poses(R, t)
    warns += mw + pose_warnings(Rf, tf, planar=True, what=what)
    return finish("noncentral", "noncentral_planar", norm, R, t, s, nullity, warns, Qn=Qn)


def _s7(Q1, Q2):
    """(P, 7) data [Q'_jQ''_4 (j=1..3), Q'_4Q''_k (k=1..3), Q'_4Q''_4] of 4-vectors Q1, Q2."""
    return np.column_stack([Q1[:, :3] * Q2[:, 3:4], Q1[:, 3:4] * Q2[:, :3], Q1[:, 3] * Q2[:, 3]])


def _homog(Q):
    return np.column_stack([Q, np.ones(len(Q))])


def noncentral_3d_design(Q0, Q1, Q2, which: str = "joint") -> np.ndarray:
    """Design matrix of the 3D-target non-central tensors (docs/algorithms.md §2.2, compact rule).

    Q0, Q1, Q2: (P, 3) (normalised). which: "V" → the single 30-column tensor
    M_23 (P, 30), unknowns [R'_3·, -R''_3·, t'3-t''3 | -R'_2·, R''_2·, -(t'2-t''2) |
    m23 (4×4)]; "joint" → V and W = M_13 stacked with their 7 shared unknowns,
    (2P, 53): [shared 7 | V: 7, m23 16 | W: -R'_1·, R''_1·, -(t'1-t''1), m13 16].
    """
    H0, H1, H2 = _homog(Q0), _homog(Q1), _homog(Q2)
    s7 = _s7(H1, H2)
    kr = np.einsum("pj,pk->pjk", H1, H2).reshape(-1, 16)
    Qa = lambda i: H0[:, i:i + 1]  # noqa: E731  (column i of the grid-0 points)
    V = [Qa(1) * s7, Qa(2) * s7, Qa(3) * kr]
    if which == "V":
        return np.hstack(V)
    z7, z16 = np.zeros_like(s7), np.zeros_like(kr)
    Vrow = np.hstack(V + [z7, z16])
    Wrow = np.hstack([Qa(0) * s7, z7, z16, Qa(2) * s7, Qa(3) * kr])
    return np.vstack([Vrow, Wrow])


def extract_3d(c: np.ndarray):
    """Normalised poses (R (3,3,3), t (3,3)) from the joint 53-vector (noncentral_3d_design)."""
    sh, v2, m23, w2, m13 = c[0:7], c[7:14], c[14:30], c[30:37], c[37:53]
    R1 = np.vstack([-w2[0:3], -v2[0:3], sh[0:3]])
    R2 = np.vstack([w2[3:6], v2[3:6], -sh[3:6]])
    lam = np.mean(np.linalg.norm(np.vstack([R1, R2]), axis=1))
    if np.linalg.det(R1) < 0:
        lam = -lam
    R1, R2 = project_so3(R1 / lam), project_so3(R2 / lam)
    dt = np.array([-w2[6], -v2[6], sh[6]]) / lam          # t' - t''
    rows, rhs = [], []
    for j in range(3):                                     # t'_j - t''_j
        r = np.zeros(6)
        r[j], r[3 + j] = 1.0, -1.0
        rows.append(r)
        rhs.append(dt[j])
    for (a, b), m in (((1, 2), m23.reshape(4, 4) / lam), ((0, 2), m13.reshape(4, 4) / lam)):
        for j in range(3):       # m_j4 = R'_aj t''_b - R'_bj t''_a
            r = np.zeros(6)
            r[3 + b] += R1[a, j]
            r[3 + a] -= R1[b, j]
            rows.append(r)
            rhs.append(m[j, 3])
        for k in range(3):       # m_4k = t'_a R''_bk - t'_b R''_ak
            r = np.zeros(6)
            r[a] += R2[b, k]
            r[b] -= R2[a, k]
            rows.append(r)
            rhs.append(m[3, k])
    tt, *_ = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)
    return np.array([np.eye(3), R1, R2]), np.array([np.zeros(3), tt[:3], tt[3:]])


def noncentral_3d(Q0, Q1, Q2) -> LinearResult:
    """Non-central calibration from three views of a 3D target (docs/algorithms.md §2.2).

    Q0, Q1, Q2: (P, 3) 3D target coordinates seen at the same P pixels (NaN rows
    dropped); P ≥ 27. The two minors V = M_23 and W = M_13 are estimated jointly
    (53 coupled variables at one common scale); rotations come from their R blocks
    (sign by det R' = +1, projected onto SO(3)), translations from the 15 linear
    equations of docs/algorithms.md §2.2 step 4. No mirror ambiguity with a 3D target.
    Returns a LinearResult(kind="noncentral"); raises DegenerateConfiguration.
    """
    what = "non-central 3D"
    Qs = common_rows([Q0, Q1, Q2], what)
    check_common_points(len(Qs[0]), MIN_3D, what)
    check_planar(Qs, what, planar=False)
    norm = Normalization.fit(Qs)
    Qn = norm.apply(Qs)
    A = noncentral_3d_design(*Qn)
    c, s, nullity, warns = solve_null_vector(A, what, verdicts=PLANAR_VERDICTS)
    R, t = extract_3d(c)
    Rf, tf = norm.unapply_poses(R, t)
    warns += pose_warnings(Rf, tf, planar=False, what=what)
    return finish("noncentral", "noncentral_3d", norm, R, t, s, nullity, warns, Qn=Qn)
