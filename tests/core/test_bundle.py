"""Ray–point bundle adjustment (docs/algorithms.md §5.5): Jacobians, convergence, robust loss,
reprojection weights and covariance, on small exact scenes built here.

Each scene: rays of a central / axial / non-central camera (camera frame = model frame of
grid 0 after the change of frame), K planar grids cut by every ray.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.calib import bundle as B
from core.calib.bundle import (BundleError, RayProblem, RayState, bundle_adjust, covariance,
                               jacobian, ray_point_distances, residuals)
from core.calib.reprojection import reprojection_weights
from core.jobs import Cancelled

KINDS = ["central", "axial", "noncentral"]


def scene(kind, K=5, P=120, seed=0, noise=0.0):
    """(problem, true state, pixels (P,2), focal) in the grid-0 frame; noise: σ in pixels
    of a virtual pinhole (focal 500 px) applied as an angular perturbation of the ray a
    grid point is cut by."""
    rng = np.random.default_rng(seed)
    f = 500.0
    px = rng.uniform(-200, 200, (P, 2))
    d = np.column_stack([px / f, np.ones(P)])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    if kind == "central":
        o = np.zeros((P, 3))
    elif kind == "axial":
        o = rng.uniform(-0.4, 0.4, P)[:, None] * np.array([1.0, 0.2, 0.0])
    else:
        o = np.column_stack([rng.uniform(-0.4, 0.4, (P, 2)), np.zeros(P)])
    Rs, ts, Qs = [], [], []
    for _ in range(K):
        R = Rotation.from_rotvec(rng.normal(0, 0.35, 3)).as_matrix()
        t = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(4, 9)])
        n = R[:, 2]
        dd = d
        if noise:
            pn = px + rng.normal(0, noise, px.shape)
            dd = np.column_stack([pn / f, np.ones(P)])
            dd /= np.linalg.norm(dd, axis=1, keepdims=True)
        lam = ((t - o) @ n) / (dd @ n)
        X = o + lam[:, None] * dd
        q = (X - t) @ R
        q[:, 2] = 0.0
        Rs.append(R), ts.append(t), Qs.append(q)
    R, t = np.array(Rs), np.array(ts)
    R0, t0 = R[0], t[0]
    Rg = np.einsum("ji,kjl->kil", R0, R)
    tg = (t - t0) @ R0
    og, dg = (o - t0) @ R0, d @ R0
    kw = {}
    if kind == "central":
        kw["center"] = og[0]
    if kind == "axial":
        ax = np.array([1.0, 0.2, 0.0]) @ R0
        kw["axis_point"], kw["axis_dir"] = og[0] - (og[0] @ ax) * 0, ax / np.linalg.norm(ax)
    st = RayState(kind, og, dg, Rg, tg, **kw)
    prob = RayProblem.build(kind, np.tile(np.arange(P), K), np.repeat(np.arange(K), P),
                            np.concatenate(Qs), P, K, 0)
    return prob, st, px, f


def perturbed(prob, st, scale, seed=1):
    par = B._Param(prob, st)
    return par.state(np.random.default_rng(seed).normal(0, scale, par.n))


@pytest.mark.parametrize("kind", KINDS)
def test_jacobian_matches_finite_differences(kind):
    prob, st, _, _ = scene(kind, K=4, P=25)
    st = perturbed(prob, st, 1e-2)
    prob = prob.with_weights(np.random.default_rng(3).uniform(0.5, 2.0, prob.n_obs))
    par = B._Param(prob, st)
    J = jacobian(prob, st).toarray()
    h = 1e-6
    Jn = np.empty_like(J)
    for c in range(par.n):
        e = np.zeros(par.n)
        e[c] = h
        Jn[:, c] = (par.residuals_and_jac(e, False)[0].ravel()
                    - par.residuals_and_jac(-e, False)[0].ravel()) / (2 * h)
    assert np.abs(J - Jn).max() < 1e-6 * max(1.0, np.abs(Jn).max())
    assert J.shape == (prob.n_residuals(), prob.n_params())
    # the structure given to least_squares(jac_sparsity=...) covers every nonzero
    S = par.sparsity().toarray() != 0
    assert np.all(S[np.abs(Jn) > 1e-9])


@pytest.mark.parametrize("kind", KINDS)
def test_jacobian_away_from_the_base_matches_finite_differences(kind):
    # scipy's solver evaluates the Jacobian at x ≠ 0: rotated ray frames, a moved axis,
    # 2×2 weights (the pose columns are those of the so(3) increment at zero rotation)
    prob, st, _, _ = scene(kind, K=4, P=25)
    rng = np.random.default_rng(4)
    prob = prob.with_weights(rng.normal(0, 1, (prob.n_obs, 2, 2)) + 2 * np.eye(2))
    par = B._Param(prob, st)
    x0 = rng.normal(0, 0.05, par.n)
    x0[par.o_pose:] = 0.0
    J = par.residuals_and_jac(x0, True)[1].toarray()
    h = 1e-6
    Jn = np.empty_like(J)
    for c in range(par.n):
        e = np.zeros(par.n)
        e[c] = h
        Jn[:, c] = (par.residuals_and_jac(x0 + e, False)[0].ravel()
                    - par.residuals_and_jac(x0 - e, False)[0].ravel()) / (2 * h)
    assert np.abs(J - Jn).max() < 1e-6 * max(1.0, np.abs(Jn).max())


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("dense", [True, False])
def test_schur_step_solves_the_damped_normal_equations(kind, dense):
    # the normal equations summed per observation (dense or sparse ray × global block)
    # against JᵀJ of the sparse Jacobian, solved in full
    prob, st, _, _ = scene(kind, K=5, P=30)
    rng = np.random.default_rng(6)
    st = perturbed(prob, st, 1e-2)
    prob = prob.with_weights(rng.normal(0, 1, (prob.n_obs, 2, 2)) + 2 * np.eye(2))
    par = B._Param(prob, st)
    sw = rng.uniform(0.5, 1.5, prob.n_obs)
    r, V = par.blocks(np.zeros(par.n), scale=sw)
    layout = B._Layout(par)
    layout.dense = dense
    lam = 1e-2
    x = B._Normal(par, r * sw[:, None], V, layout).step(lam)
    J = jacobian(prob, st).toarray() * np.repeat(sw, 2)[:, None]
    H = J.T @ J
    H[np.diag_indices_from(H)] *= 1.0 + lam
    ref = np.linalg.solve(H, -J.T @ (r * sw[:, None]).ravel())
    assert np.abs(x - ref).max() < 1e-7 * np.abs(ref).max()


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("solver", ["schur", "scipy"])
def test_converges_to_the_exact_solution(kind, solver):
    prob, truth, _, _ = scene(kind)
    start = perturbed(prob, truth, 3e-3)
    assert ray_point_distances(prob, start).max() > 1e-3
    sol = bundle_adjust(prob, start, solver=solver, max_nfev=200)
    ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(sol.state.directions, truth.directions),
                                               axis=1),
                                np.einsum("ij,ij->i", sol.state.directions, truth.directions)))
    assert ang.max() < 1e-6
    assert np.abs(sol.state.R - truth.R).max() < 1e-8
    assert np.abs(sol.state.t - truth.t).max() < 1e-7
    np.testing.assert_array_equal(sol.state.R[0], truth.R[0])     # gauge kept
    assert sol.residuals.shape == (prob.n_obs, 2) and sol.cost < 1e-16


def test_two_point_jacobian_with_sparsity_agrees():
    prob, truth, _, _ = scene("central", K=3, P=30)
    start = perturbed(prob, truth, 1e-3)
    a = bundle_adjust(prob, start, solver="scipy", jac="analytic")
    b = bundle_adjust(prob, start, solver="scipy", jac="2-point")
    assert np.abs(a.state.directions - b.state.directions).max() < 1e-6
    with pytest.raises(BundleError):
        bundle_adjust(prob, start, solver="scipy", jac="3-point")


def test_robust_loss_resists_gross_errors():
    prob, truth, _, _ = scene("central", K=6, P=80)
    Q = prob.points.copy()
    bad = np.random.default_rng(5).choice(prob.n_obs, prob.n_obs // 10, replace=False)
    Q[bad, :2] += 0.5                                     # gross errors, target units
    p2 = RayProblem.build("central", prob.ray_index, prob.grid_index, Q, prob.n_rays,
                          prob.n_grids, 0)
    plain = bundle_adjust(p2, truth)
    robust = bundle_adjust(p2, truth, loss="soft_l1", f_scale=1e-3, max_nfev=200)
    good = np.setdiff1d(np.arange(prob.n_obs), bad)

    def err(sol):
        return np.linalg.norm(sol.state.t - truth.t, axis=1).max()

    assert err(robust) < 0.2 * err(plain)
    assert np.median(ray_point_distances(p2, robust.state)[good]) < \
        0.2 * np.median(ray_point_distances(p2, plain.state)[good])


def test_reprojection_weights_turn_residuals_into_pixels():
    """For a pinhole ray field, the weighted ray–point residual equals the image-plane
    displacement of the observed point (first order)."""
    prob, truth, px, f = scene("central", K=4, P=400, seed=2)
    Q = prob.points.copy()
    rng = np.random.default_rng(7)
    Q[:, :2] += rng.normal(0, 1e-3, (prob.n_obs, 2))
    p2 = RayProblem.build("central", prob.ray_index, prob.grid_index, Q, prob.n_rays,
                          prob.n_grids, 0)
    W = reprojection_weights(p2, truth, px)
    r_px = np.einsum("mab,mb->ma", W, residuals(p2, truth))
    # exact reprojection through the virtual pinhole of the scene (grid-0 frame)
    X = truth.mapped_points(p2)
    # the scene's camera frame (directions (x/f, y/f, 1)) recovered from the rays
    dcam = np.column_stack([px / f, np.ones(len(px))])
    dcam /= np.linalg.norm(dcam, axis=1, keepdims=True)
    U, _, Vt = np.linalg.svd(dcam.T @ truth.directions)
    Rm = U @ Vt                                          # model → camera rotation
    Xc = (X - truth.center) @ Rm.T
    proj = f * Xc[:, :2] / Xc[:, 2:]
    e_true = proj - px[p2.ray_index]
    ratio = np.linalg.norm(r_px, axis=1) / np.linalg.norm(e_true, axis=1)
    assert np.median(np.abs(ratio - 1)) < 0.02
    assert np.abs(np.linalg.norm(r_px, axis=1) - np.linalg.norm(e_true, axis=1)).max() < 0.05


def test_covariance_agrees_with_monte_carlo():
    """Predicted ray-direction spread vs the spread over 20 noise draws (within 30%)."""
    prob, truth, px, f = scene("central", K=5, P=40, seed=3)
    dirs = []
    for s in range(20):
        rng = np.random.default_rng(100 + s)
        Q = truth.mapped_points(prob)                    # exact mapped points (model frame)
        Xn = Q.copy()
        d = truth.directions[prob.ray_index]
        lam = np.einsum("mi,mi->m", Xn - truth.center, d)
        perp = rng.normal(0, 1, (prob.n_obs, 3))
        perp -= np.einsum("mi,mi->m", perp, d)[:, None] * d
        Xn = Xn + perp * (0.5 / f) * lam[:, None]        # 0.5 px angular noise, isotropic
        Qn = np.einsum("mji,mj->mi", truth.R[prob.grid_index], Xn - truth.t[prob.grid_index])
        pr = RayProblem.build("central", prob.ray_index, prob.grid_index, Qn, prob.n_rays,
                              prob.n_grids, 0)
        sol = bundle_adjust(pr, truth, max_nfev=30)
        dirs.append(sol.state.directions)
    dirs = np.array(dirs)                                # (20, P, 3)
    spread = np.sqrt(np.mean(np.sum((dirs - dirs.mean(0)) ** 2, axis=2), axis=0) / 2)
    # prediction: the noise is 0.5/f rad × depth, i.e. 0.5 px once each observation is
    # weighted by f / depth
    lam = np.einsum("mi,mi->m", truth.mapped_points(prob) - truth.center,
                    truth.directions[prob.ray_index])
    pw = prob.with_weights(f / lam)
    cov = covariance(pw, truth, sigma=0.5)
    pred = cov.direction_std_rad()
    ratio = np.median(spread / pred)
    assert 0.7 < ratio < 1.3
    assert cov.poses.shape == (4, 6, 6) and cov.shared.shape == (3, 3)
    assert not cov.rank_deficient


def test_cancel_and_bad_input():
    prob, truth, _, _ = scene("noncentral", K=3, P=20)
    start = perturbed(prob, truth, 1e-3)
    with pytest.raises(Cancelled):
        bundle_adjust(prob, start, cancel=lambda: True)
    with pytest.raises(BundleError, match="loss"):
        bundle_adjust(prob, start, loss="l7")
    one = RayProblem.build("noncentral", prob.ray_index[prob.grid_index == 0],
                           prob.grid_index[prob.grid_index == 0],
                           prob.points[prob.grid_index == 0], prob.n_rays, 1, 0)
    with pytest.raises(BundleError, match="fewer than 2 grids"):
        bundle_adjust(one, RayState("noncentral", truth.origins, truth.directions,
                                    truth.R[:1], truth.t[:1]))
