"""The places where the thesis is misprinted or incomplete (the corrections and reformulations
of docs/algorithms.md): each test fails if the corrected form is replaced by the printed one."""

import numpy as np

from core.calib import axial_planar, central_planar, noncentral_planar, pose_from_rays
from core.calib.degeneracy import solve_null_vector
from core.calib.linear_central import RV, dlt_homography, virtual_K
from core.calib.linear_noncentral import extract_planar, noncentral_planar_design
from core.calib.normalize import Normalization
from core.sfm.pose import linear_noncentral
from core.sim.truth import make_truth, pose_errors


def test_planar_central_is_plane_based_calibration():
    """docs/algorithms.md §3.3 (reformulation): H_0y ~ K_v R_v [r1 r2 t-O] with
    K_v = [[Oz,0,Ox],[0,Oz,Oy],[0,0,1]], R_v = diag(1,1,-1): a virtual pinhole of focal
    length O_z."""
    tr = make_truth("central", K=3, n=100, seed=0)
    O = tr.center
    for y in (1, 2):
        H = dlt_homography(tr.Q[y][:, :2], tr.Q[0][:, :2])
        M = np.column_stack([tr.R[y][:, 0], tr.R[y][:, 1], tr.t[y] - O])
        Hv = virtual_K(O) @ RV @ M
        Hv /= np.linalg.norm(Hv)
        H = H * np.sign(H.ravel() @ Hv.ravel())
        np.testing.assert_allclose(H, Hv, atol=1e-10)
    res = central_planar(list(tr.Q))
    np.testing.assert_allclose(res.center, O, atol=1e-9)


def test_noncentral_planar_affine_ambiguity_removed_by_orthonormality():
    """docs/algorithms.md §2.3 (reformulation): the null vector fixes the motion only up to
    A = [[1,0,α1],[0,1,α2],[0,0,σ]]; the data cannot remove it (collinearity is
    affine-invariant), orthonormality does."""
    tr = make_truth("rig", K=3, n=150, seed=1)
    norm = Normalization.fit(list(tr.Q))
    Qn = norm.apply(list(tr.Q))
    c, *_ = solve_null_vector(noncentral_planar_design(*Qn), "test")
    R, t, A = extract_planar(c, "test")
    assert abs(A[0, 2]) + abs(A[1, 2]) > 1e-3 and abs(A[2, 2] - 1) > 1e-3   # a real correction
    # any affine map fixing grid 0's plane keeps every pixel's points collinear
    Af = np.array([[1, 0, 0.3], [0, 1, -0.2], [0, 0, 1.7]])
    X = np.stack([Q @ (Af @ tr.R[k]).T + Af @ tr.t[k] for k, Q in enumerate(tr.Q)], 1)
    d1, d2 = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]
    assert np.abs(np.cross(d1, d2)).max() < 1e-9 * np.abs(d1).max() ** 2
    res = noncentral_planar(*tr.Q)
    assert max(pose_errors(res.R, res.t, tr.R, tr.t)) < 1e-9


def test_axial_planar_completion_recovers_the_eliminated_coefficient():
    """docs/algorithms.md §4.4 (completion): after the coplanarity elimination, u = λ t'_3
    solves six quadratics; the poses and the axis then follow exactly (the thesis leaves
    this step out)."""
    for seed in range(3):
        tr = make_truth("axial", K=3, n=150, seed=seed)
        res = axial_planar(*tr.Q)
        assert max(pose_errors(res.R, res.t, tr.R, tr.t)) < 1e-8
        assert abs(abs(res.axis_dir @ tr.axis_dir) - 1) < 1e-12


def test_homogeneous_pose_system_for_central_rays():
    """docs/algorithms.md §7.3 (reformulation): with central rays the pose system is homogeneous
    in (r1, r2, t-O); solving it as inhomogeneous is meaningless, the null vector is exact."""
    tr = make_truth("central", K=3, n=80, seed=2)
    o = np.broadcast_to(tr.center, tr.d.shape)
    R_bad, t_bad, cond = linear_noncentral(o, tr.d, tr.Q[2], planar=True)
    assert np.abs(R_bad - tr.R[2]).max() > 1e-2 or np.abs(t_bad - tr.t[2]).max() > 1e-2
    R, t = pose_from_rays(o, tr.d, tr.Q[2], kind="central", refine=False)
    np.testing.assert_allclose(R, tr.R[2], atol=1e-10)
    np.testing.assert_allclose(t, tr.t[2], atol=1e-10)
