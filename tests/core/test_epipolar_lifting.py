"""Lifted coordinates (docs/epipolar.md §1.6): Sturm's 4-lift, Barreto's Veronese map Γ, lifted
conics, lines, envelopes and collineations, with the reconstructed eq. 19 transformation rules."""
import numpy as np
import pytest

from core import epipolar as ep
from core.epipolar.lifting import (D_TILDE, L_6TO4, conic_from_lifted, gamma, lift_collineation,
                                   lift_conic, lift_envelope, lift_line, lift_transform,
                                   sturm_lift, veronese_lift)

rng = np.random.default_rng(7)


def rand_h(n=20):
    return rng.normal(size=(n, 3))


def rand_sym():
    A = rng.normal(size=(3, 3))
    return A + A.T


def test_gamma_is_symmetric_bilinear_and_lifts_points():
    x, y, z = rand_h(), rand_h(), rand_h()
    assert np.allclose(gamma(x, y), gamma(y, x))
    assert np.allclose(gamma(2 * x + z, y), 2 * gamma(x, y) + gamma(z, y))
    p = x[0]
    assert np.allclose(veronese_lift(p[None])[0],
                       [p[0] ** 2, p[0] * p[1], p[1] ** 2, p[0] * p[2], p[1] * p[2], p[2] ** 2])


def test_sturm_lift_is_L_times_veronese_lift():
    x = rand_h()
    assert np.allclose(sturm_lift(x), veronese_lift(x) @ L_6TO4.T)


def test_lifted_conic_and_conjugacy():
    C = rand_sym()
    x, y = rand_h(), rand_h()
    w = lift_conic(C)
    assert np.allclose(np.einsum("ni,ij,nj->n", x, C, x), veronese_lift(x) @ w)
    assert np.allclose(np.einsum("ni,ij,nj->n", x, C, y), gamma(x, y) @ w)
    assert np.allclose(conic_from_lifted(w), C)


def test_lifted_lines_line_pairs_and_envelopes():
    n, m = rng.normal(size=3), rng.normal(size=3)
    x = rand_h()
    # a line is a rank-1 conic n n^T (eq. 12)
    assert np.allclose(veronese_lift(x) @ lift_line(n), (x @ n) ** 2)
    # a line pair m l^T + l m^T lifts to D~ Γ(m, l) up to a factor 2 (eq. 11)
    assert np.allclose(lift_conic(np.outer(m, n) + np.outer(n, m)), 2 * D_TILDE @ gamma(m, n))
    # envelopes lift without factors 2; a line is tangent iff n~^T ω~* = 0 (eq. 13)
    Cs = rand_sym()
    tangent_value = n @ Cs @ n
    assert np.isclose(lift_line(n) @ lift_envelope(Cs), tangent_value)
    a, b = rng.normal(size=3), rng.normal(size=3)
    assert np.allclose(lift_envelope(np.outer(a, b) + np.outer(b, a)), 2 * gamma(a, b))  # eq. 14
    assert np.allclose(lift_envelope(np.outer(a, a)), gamma(a, a))  # eq. 15


def test_lifted_collineation_properties_eq18():
    H, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    x, y = rand_h(), rand_h()
    LH = lift_collineation(H)
    assert np.allclose(gamma(x @ H.T, y @ H.T), gamma(x, y) @ LH.T)
    assert np.allclose(lift_collineation(np.linalg.inv(H)), np.linalg.inv(LH))
    assert np.allclose(lift_collineation(H @ B), LH @ lift_collineation(B))
    assert np.allclose(lift_collineation(H.T), np.linalg.inv(D_TILDE) @ LH.T @ D_TILDE)
    assert np.allclose(lift_collineation(np.eye(3)), np.eye(6))


def test_transformation_rules_eq19():
    H = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    LH = lift_collineation(H)
    Hi = np.linalg.inv(H)
    C, Cs = rand_sym(), rand_sym()
    n = rng.normal(size=3)
    # point conic Ω -> H^-T Ω H^-1 : ω~ -> H~^-T ω~
    assert np.allclose(lift_conic(Hi.T @ C @ Hi), np.linalg.inv(LH).T @ lift_conic(C))
    # lines n -> H^-T n : n~ -> H~^-T n~
    assert np.allclose(lift_line(Hi.T @ n), np.linalg.inv(LH).T @ lift_line(n))
    # envelopes Ω* -> H Ω* H^T : ω~* -> H~ ω~*
    assert np.allclose(lift_envelope(H @ Cs @ H.T), LH @ lift_envelope(Cs))
    # correlation n = G x : n~ = D~ G~ x~
    G, x = rng.normal(size=(3, 3)), rng.normal(size=3)
    assert np.allclose(lift_line(G @ x), D_TILDE @ lift_collineation(G) @ veronese_lift(x[None])[0])


@pytest.mark.parametrize("lifting", ["plain", "sturm4", "veronese6"])
def test_lifted_normalisation(lifting):
    px = rng.uniform(0, 1000, (15, 2))
    T = ep.normalising_transform(px)
    Tl = lift_transform(T, lifting)
    q = np.column_stack([px, np.ones(len(px))]) @ T.T
    assert np.allclose(ep.lift(px, lifting) @ Tl.T, ep.lift(q[:, :2], lifting))
    pn = q[:, :2]
    assert np.isclose(np.linalg.norm(pn - pn.mean(0), axis=1).mean(), np.sqrt(2))


def test_sturm_lift_refuses_non_similarity():
    with pytest.raises(ValueError, match="isotropic"):
        lift_transform(np.diag([1.0, 2.0, 1.0]), "sturm4")
