"""One test per misprint of the papers listed in docs/epipolar.md §8: each checks the corrected
formula and, where the printed one is well-formed, that the printed one fails."""
import numpy as np
import pytest

from core import epipolar as ep
from core.epipolar.cameras import (THETA_T, delta_c, delta_r, division_B, phi_T, sturm_B_c,
                                   sturm_intrinsics, sturm_mirror_B)
from core.epipolar.estimate import design_matrix
from core.epipolar.lifting import gamma, lift_conic, lift_line, skew, sturm_lift, veronese_lift
from core.epipolar.synthetic import demo_cameras, pair_cameras, sample_scene

rng = np.random.default_rng(5)
C = demo_cameras()


def test_S_eq1_perspective_ray_starts_at_t_p():
    # Q = t_p + λ_p D_p with D_p = R_p^T K_p^{-1} q_p (printed t_n, λ_n, D_n)
    cam = C["persp"]
    X = cam.center + rng.uniform(1, 3, (10, 1)) * (cam.R.T @ [0.1, -0.05, 1.0])
    q = np.column_stack([cam.project(X), np.ones(10)])
    D = q @ np.linalg.inv(cam.K).T @ cam.R
    lam = ((X - cam.center) * D).sum(1) / (D * D).sum(1)
    assert np.allclose(cam.center + lam[:, None] * D, X)


def test_S_eq3_affine_backprojection_needs_R_bar_transpose():
    a = C["affine"]
    M = a.M_a()
    assert M.shape == (3, 3) and np.linalg.matrix_rank(M) == 2
    X = rng.normal(size=(10, 3))
    q = np.column_stack([a.project(X), np.ones(10)]) * 2.5  # any scale q3
    lam = ((q[:, 2:] * X - q @ M.T) @ a.r3)
    assert np.allclose(q[:, 2:] * X, q @ M.T + lam[:, None] * a.r3)
    with pytest.raises(ValueError):  # the printed full R^T cannot multiply the 2-row factor
        a.R.T @ np.linalg.solve(a.Ka, np.zeros((2, 3)))[:, :2].T


def test_S_sec23_mirror_model_enters_only_through_r_x0_y0():
    m, k, d, t1, t2 = 0.8, 300.0, 1.3, 400.0, 350.0
    B = sturm_mirror_B(m, k, d, t1, t2)
    r, x0, y0 = sturm_intrinsics(m, k, d, t1, t2)
    assert np.allclose(B, 4 * m * m * d * d * sturm_B_c(r, x0, y0))
    # ray-mirror simulation: a mirror point of Z = m(X²+Y²) − 1/(4m) seen orthographically
    XY = rng.uniform(-0.5, 0.5, (20, 2))
    Z = m * (XY ** 2).sum(1) - 1 / (4 * m)
    P = np.column_stack([XY, Z])  # direction from the focus (origin) to the mirror point
    q = np.column_stack([k * XY[:, 0] + t1, k * XY[:, 1] + t2, np.full(20, d)])
    D = sturm_lift(q) @ B.T
    assert np.allclose(np.cross(D, P), 0, atol=1e-9 * np.abs(D).max())
    assert np.all((D * P).sum(1) > 0)


def test_S_sec33_F_has_no_extra_K_p():
    c_p, c_c = pair_cameras("persp", "para")
    _, (pp, pc) = sample_scene([c_p, c_c], 50, rng)
    B = c_c.back_matrix("sturm4")
    good = ep.fundamental.sturm_persp_para_F(c_p.K, c_p.R, c_p.center, c_c.R, c_c.center, B)
    printed = (np.linalg.inv(c_p.K).T @ skew(c_p.R @ (c_c.center - c_p.center)) @ c_p.K
               @ c_p.R @ c_c.R.T @ B)
    spec = ep.pair_spec("persp", "para")
    d_good = ep.epipolar_residuals(ep.Fundamental(good, spec), pp, pc)[0]
    d_bad = ep.epipolar_residuals(ep.Fundamental(printed, spec), pp, pc)[0]
    assert np.max(d_good) < 1e-8 and np.median(d_bad) > 50


def test_S_sec5_unlifted_perspective_with_hyperbolic_has_no_3x6_form():
    c_p, c_h = pair_cameras("persp", "hyper")
    _, (pp, ph) = sample_scene([c_p, c_h], 200, rng)
    T1, T2 = ep.normalising_transform(pp), ep.normalising_transform(ph)
    l1 = ep.lift(pp, "plain") @ T1.T
    l2 = ep.lift(ph, "veronese6") @ ep.lift_transform(T2, "veronese6").T
    s = np.linalg.svd(design_matrix(l1, l2), compute_uv=False)
    assert s[-1] / s[0] > 1e-6  # no null vector: dimension 0
    assert ep.pair_spec("persp", "hyper").shape == (6, 6)  # both views lifted instead


def test_B_eq6_fourth_entry_of_gamma():
    x, y = rng.normal(size=3), rng.normal(size=3)
    A = rng.normal(size=(3, 3))
    Om = A + A.T
    assert np.isclose(x @ Om @ y, lift_conic(Om) @ gamma(x, y))
    printed = gamma(x, y).copy()
    printed[3] = (x[0] * y[0] + x[2] * y[0]) / 2
    assert not np.isclose(x @ Om @ y, lift_conic(Om) @ printed)


def test_B_sec23_f_is_a_right_null_vector_and_B_stacks_column_major():
    c1, c2 = pair_cameras("para6", "para6")
    _, (p1, p2) = sample_scene([c1, c2], 60, rng)
    F = ep.fundamental_from_cameras(c1, c2).F
    T1, T2 = ep.normalising_transform(p1), ep.normalising_transform(p2)
    L1, L2 = ep.lift_transform(T1, "veronese6"), ep.lift_transform(T2, "veronese6")
    l1, l2 = ep.lift(p1, "veronese6") @ L1.T, ep.lift(p2, "veronese6") @ L2.T
    Fn = np.linalg.solve(L1.T, F) @ np.linalg.inv(L2)
    Fn /= np.linalg.norm(Fn)
    Psi = design_matrix(l1, l2)  # rows kron(l1, l2), unit norm
    assert np.abs(Psi @ Fn.reshape(-1)).max() < 1e-12
    # Barreto's rows kron(x~', y~') with y~'^T F x~' = 0: unknown = column-major F
    Psi_B = design_matrix(l2, l1)
    assert np.abs(Psi_B @ Fn.reshape(-1, order="F")).max() < 1e-12
    assert np.abs(Psi_B @ Fn.reshape(-1)).max() > 1e-3


@pytest.mark.parametrize("xi", [0.0, 0.4, 0.8, 1.0])
def test_B_eq21_delta_c_maps_lines_to_catadioptric_line_images(xi):
    n = rng.normal(size=3)
    # points of the CPP on the plane n·x = 0, imaged by ħ
    a, b = np.linalg.svd(n[None])[2][1:]
    X = rng.normal(size=(20, 1)) * a + rng.normal(size=(20, 1)) * b
    img = np.column_stack([X[:, :2], X[:, 2] + xi * np.linalg.norm(X, axis=1)])
    w = delta_c(xi) @ lift_line(n)
    assert np.allclose(veronese_lift(img) @ w, 0, atol=1e-12)
    if xi == 0:
        assert np.allclose(delta_c(0.0), np.eye(6))  # ħ is the identity for ξ = 0


def test_B_eq21_delta_r_maps_lines_to_division_line_images():
    xi_d = -0.25
    n = rng.normal(size=3)
    a, b = np.linalg.svd(n[None])[2][1:]
    X = rng.normal(size=(20, 1)) * a + rng.normal(size=(20, 1)) * b
    cam = ep.Division(xi_d=xi_d)
    img = cam.project(X)
    ok = np.isfinite(img).all(1)
    w = delta_r(xi_d) @ lift_line(n)
    assert np.allclose(ep.lift(img[ok], "veronese6") @ w, 0, atol=1e-10)


def test_B_eq26_27_corrected_rows_back_project():
    assert THETA_T.shape == (3, 6) and phi_T(0.1).shape == (3, 6)
    # para (ξ = 1), calibrated: x = Θ^T x~'
    X = rng.normal(size=(10, 3))
    X /= np.linalg.norm(X, axis=1, keepdims=True)
    img = X[:, :2] / (X[:, 2:] + 1)
    d = ep.lift(img, "veronese6") @ THETA_T.T
    assert np.allclose(d / np.linalg.norm(d, axis=1, keepdims=True), X)
    # distortion: x = Φ^T x~' inverts the division model (eq. 4)
    xi = -0.2
    q = rng.uniform(-1, 1, (10, 2))
    und = ep.lift(q, "veronese6") @ phi_T(xi).T
    assert np.allclose(und[:, :2] / und[:, 2:], q / (1 + xi * (q ** 2).sum(1))[:, None])
    # Θ^T is diag(2,2,1) times the transpose of the last three columns of Δ~_c(1)
    assert np.allclose(THETA_T, np.diag([2, 2, 1.0]) @ delta_c(1.0)[:, 3:].T)
    assert np.allclose(phi_T(xi), np.diag([2, 2, 1.0]) @ delta_r(xi)[:, 3:].T)
    assert np.allclose(division_B(xi, 0, 0) @ ep.lifting.L_6TO4, phi_T(xi))


def test_B_sec43_spurious_root_and_eq25_envelope():
    para_like = ep.Unified(xi=0.999999999, Hc=np.eye(3))
    X = rng.normal(size=(8, 3))
    X[:, 2] = np.abs(X[:, 2])
    _, xm = para_like.backproject_roots(para_like.project(X))
    assert np.allclose(xm / np.linalg.norm(xm, axis=1, keepdims=True), [[0, 0, -1]] * 8, atol=1e-4)
    hyp = ep.Unified(xi=0.6, Hc=np.array([[300.0, 0, 500], [0, 310, 380], [0, 0, 1]]))
    X = X[np.isfinite(hyp.project(X)).all(1)]
    px = hyp.project(X)
    xp, xm = hyp.backproject_roots(px)
    assert np.allclose(np.cross(xp, X), 0, atol=1e-9 * np.abs(X).max() * np.abs(xp).max())
    env = ep.lift(px, "veronese6") @ hyp.envelope_matrix().T
    g = gamma(xp, xm)
    for a, b in zip(env, g):
        assert ep.same_up_to_scale(a[:, None], b[:, None]) < 1e-9


def test_B_table2_persp_division_uses_phi_not_lifted_phi():
    c_p, c_d = pair_cameras("persp", "division6")
    E = ep.essential(c_d, c_p)
    F = (np.linalg.inv(c_p.K).T @ E @ np.linalg.inv(c_d.K) @ phi_T(c_d.xi_d)
         @ ep.lift_collineation(c_d.centring()))
    assert F.shape == (3, 6)
    truth = ep.fundamental_from_cameras(c_p, c_d, "persp", "division6").F
    assert ep.same_up_to_scale(F, truth) < 1e-10


def test_xi_and_xi_d_are_separate_and_para_equals_division():
    p = ep.Para(r=230.0, x0=512.0, y0=384.0)
    d = ep.Division(K=np.diag([115.0, 115.0, 1.0]), xi_d=-1 / 230.0 ** 2, cx=512.0, cy=384.0)
    px = rng.uniform(0, 1000, (20, 2))
    assert np.allclose(p.rays(px)[1], d.rays(px)[1])
    assert not hasattr(p, "xi_d") and not hasattr(d, "xi")
