"""Lifted fundamental matrices of every catalogue pair (docs/epipolar.md §2.2): ground truth,
shape, rank, linear estimation (noise-free and noisy), the structured persp · hyperbolic fit, and
the pairs without a bilinear form."""
import numpy as np
import pytest

from core import epipolar as ep
from core.epipolar.estimate import fit_hyperbolic, hyper_fundamental
from core.epipolar.lifting import conic_from_lifted, lift, skew
from core.epipolar.synthetic import PAIR_TYPES, add_noise, pair_cameras, sample_scene


def scene(k1, k2, n, seed):
    c1, c2 = pair_cameras(k1, k2)
    _, (p1, p2) = sample_scene([c1, c2], n, np.random.default_rng(seed))
    return c1, c2, p1, p2


SHAPES = {  # docs/epipolar.md §2.2: (size, rank)
    ("persp", "persp"): ((3, 3), 2), ("affine", "affine"): ((3, 3), 2),
    ("persp", "affine"): ((3, 3), 2), ("persp", "para"): ((3, 4), 2),
    ("affine", "para"): ((3, 4), 2), ("para", "para"): ((4, 4), 2),
    ("persp", "para6"): ((3, 6), 2), ("persp", "division"): ((3, 4), 2),
    ("persp", "division6"): ((3, 6), 2), ("para6", "para6"): ((6, 6), 2),
    ("para6", "division6"): ((6, 6), 2), ("para", "division"): ((4, 4), 2),
    ("division", "division"): ((4, 4), 2), ("division6", "division6"): ((6, 6), 2),
    ("persp", "hyper"): ((6, 6), 3), ("hyper", "persp"): ((6, 6), 3),
    ("para", "persp"): ((4, 3), 2),
}


@pytest.mark.parametrize("k1,k2", PAIR_TYPES)
def test_ground_truth_F_satisfies_correspondences_with_spec_shape_and_rank(k1, k2):
    c1, c2, p1, p2 = scene(k1, k2, 120, 0)
    fund = ep.fundamental_from_cameras(c1, c2, k1, k2)
    shape, rank = SHAPES[(k1, k2)]
    assert fund.F.shape == shape == fund.spec.shape
    assert fund.spec.rank == rank
    # algebraic residual at machine precision, relative to the norms involved
    l1, l2 = lift(p1, fund.spec.lift1), lift(p2, fund.spec.lift2)
    alg = np.abs(np.einsum("ni,ij,nj->n", l1, fund.F, l2))
    assert np.max(alg / (np.linalg.norm(l1, axis=1) * np.linalg.norm(l2, axis=1))) < 1e-14
    d1, d2, e = ep.epipolar_residuals(fund, p1, p2)
    assert np.nanmax(d1) < 1e-6 and np.nanmax(d2) < 1e-6 and np.max(e) < 1e-8
    # rank in normalised coordinates (the pixel-unit singular values span many decades)
    T1, T2 = ep.normalising_transform(p1), ep.normalising_transform(p2)
    Fn = np.linalg.solve(ep.lift_transform(T1, fund.spec.lift1).T, fund.F) @ np.linalg.inv(
        ep.lift_transform(T2, fund.spec.lift2))
    s = np.linalg.svd(Fn, compute_uv=False)
    s /= s[0]
    assert s[rank - 1] > 1e-6
    assert np.all(s[rank:] < 1e-12)


@pytest.mark.parametrize("k1,k2", PAIR_TYPES)
def test_noise_free_linear_estimate_equals_ground_truth_up_to_scale(k1, k2):
    c1, c2, p1, p2 = scene(k1, k2, 120, 1)
    truth = ep.fundamental_from_cameras(c1, c2, k1, k2)
    for refine in (False, True):
        est = ep.estimate_fundamental(p1, p2, k1, k2, refine=refine)
        assert ep.same_up_to_scale(est.F, truth.F) < 1e-7


HYPER_PAIRS = [("persp", "hyper"), ("hyper", "persp")]
# every pair on seed 2; the hyperbolic pairs (structured refinement over eq. 31's factors,
# started from a grid) on two more scenes
NOISY_CASES = [(k1, k2, 2) for k1, k2 in PAIR_TYPES] + [
    (k1, k2, seed) for k1, k2 in HYPER_PAIRS for seed in (5, 7)]


def rms(fund, q1, q2):
    return np.sqrt(np.mean(ep.epipolar_residuals(fund, q1, q2)[2] ** 2))


@pytest.mark.parametrize("k1,k2,seed", NOISY_CASES)
def test_noisy_estimate_residual_within_20_percent_of_noise(k1, k2, seed):
    sigma = 0.5
    c1, c2, p1, p2 = scene(k1, k2, 300, seed)
    rng = np.random.default_rng(3)
    q1, q2 = add_noise(p1, sigma, rng), add_noise(p2, sigma, rng)
    est = ep.estimate_fundamental(q1, q2, k1, k2)
    assert 0.8 * sigma < rms(est, q1, q2) < 1.2 * sigma
    # and it is close to the truth on the clean points
    assert rms(est, p1, p2) < 0.5 * sigma


def test_hyperbolic_F_in_factored_form_equals_eq31():
    # F = D~ Λ(K^-T E) Δ~_c^T Λ(H_c)^-1, the parametrisation the refinement fits
    c_p, c_h, _, _ = scene("persp", "hyper", 10, 0)
    G = np.linalg.inv(c_p.K).T @ ep.essential(c_h, c_p)
    F = hyper_fundamental(G, c_h.xi, c_h.Hc)
    assert ep.same_up_to_scale(F, ep.fundamental_from_cameras(c_p, c_h).F) < 1e-12
    assert ep.same_up_to_scale(F, hyper_fundamental(3 * G, c_h.xi, 2 * c_h.Hc)) < 1e-12


@pytest.mark.parametrize("k1,k2", HYPER_PAIRS)
def test_structured_hyperbolic_fit_recovers_the_cameras_without_noise(k1, k2):
    c1, c2, p1, p2 = scene(k1, k2, 120, 1)
    c_p, c_h = (c1, c2) if k1 == "persp" else (c2, c1)
    fit = fit_hyperbolic(p1, p2, k1, k2)
    truth = ep.fundamental_from_cameras(c1, c2, k1, k2)
    assert ep.same_up_to_scale(fit.fundamental.F, truth.F) < 1e-9
    assert abs(fit.xi - c_h.xi) < 1e-8
    assert np.allclose(fit.Hc, c_h.Hc, rtol=1e-8, atol=1e-6)
    G = np.linalg.inv(c_p.K).T @ ep.essential(c_h, c_p)
    assert ep.same_up_to_scale(fit.G, G) < 1e-8
    assert np.max(np.abs(fit.residuals)) < 1e-8
    assert fit.leverage.sum() == pytest.approx(13, abs=1e-6)  # trace of the hat matrix


@pytest.mark.parametrize("k1,k2", HYPER_PAIRS)
def test_hyperbolic_estimate_has_line_pair_curves_unlike_the_linear_one(k1, k2):
    # why the structured refinement: the papers' linear estimate (SVD rank truncation) is
    # not a valid persp·hyper F: its perspective-side curves are no line pairs, and it
    # is much farther from the data
    sigma = 0.5
    c1, c2, p1, p2 = scene(k1, k2, 150, 2)
    rng = np.random.default_rng(3)
    q1, q2 = add_noise(p1, sigma, rng), add_noise(p2, sigma, rng)
    est = ep.estimate_fundamental(q1, q2, k1, k2)
    plain = ep.estimate_fundamental(q1, q2, k1, k2, refine=False)

    def flatness(fund):  # median |λ_min| / |λ_max| of the perspective-side conics
        F, qp, qh = (fund.F, q1, q2) if k1 == "persp" else (fund.F.T, q2, q1)
        Ti = np.linalg.inv(ep.normalising_transform(qp))  # conics in normalised units
        C = [Ti.T @ conic_from_lifted(c) @ Ti for c in lift(qh, "veronese6") @ F.T]
        w = np.sort(np.abs(np.linalg.eigvalsh(C)), axis=1)
        return np.median(w[:, 0] / w[:, 2])

    assert flatness(est) < 1e-9
    assert flatness(plain) > 1e-5
    assert rms(plain, q1, q2) > 1.5 * rms(est, q1, q2)


def test_structured_hyperbolic_fit_refuses_other_pairs_and_too_few_points():
    c1, c2, p1, p2 = scene("persp", "hyper", 40, 0)
    with pytest.raises(ValueError, match="not a perspective"):
        fit_hyperbolic(p1, p2, "persp", "para")
    with pytest.raises(ep.TooFewCorrespondences, match="more than 36"):
        fit_hyperbolic(p1[:36], p2[:36], "persp", "hyper")


def test_papers_linear_estimator_without_refinement_is_far_off_for_4x4():
    # guards the reason for the Sampson refinement: SVD truncation of a noisy 4x4
    c1, c2, p1, p2 = scene("para", "para", 300, 2)
    rng = np.random.default_rng(3)
    q1, q2 = add_noise(p1, 0.5, rng), add_noise(p2, 0.5, rng)
    plain = ep.estimate_fundamental(q1, q2, "para", "para", refine=False)
    refined = ep.estimate_fundamental(q1, q2, "para", "para")
    r = [np.sqrt(np.mean(ep.epipolar_residuals(f, q1, q2)[2] ** 2)) for f in (plain, refined)]
    assert r[0] > 4 * r[1]


@pytest.mark.parametrize("k1,k2", [("hyper", "hyper"), ("hyper", "para"), ("para", "hyper"),
                                   ("hyper", "division"), ("division6", "hyper"),
                                   ("affine", "hyper")])
def test_pairs_without_bilinear_form_are_refused(k1, k2):
    with pytest.raises(ep.NoBilinearForm, match="hyperbolic"):
        ep.pair_spec(k1, k2)


def test_transposed_pair_is_the_transpose():
    c1, c2, _, _ = scene("persp", "para", 10, 0)
    a = ep.fundamental_from_cameras(c1, c2)
    b = ep.fundamental_from_cameras(c2, c1)
    assert ep.same_up_to_scale(a.F.T, b.F) < 1e-12
    assert b.spec.shape == (4, 3)


def test_too_few_correspondences_refused():
    c1, c2, p1, p2 = scene("persp", "para", 10, 0)
    with pytest.raises(ep.TooFewCorrespondences, match="at least 11"):
        ep.estimate_fundamental(p1[:10], p2[:10], "persp", "para")


def test_degenerate_scene_refused():
    # all points on a plane through both centres: F is not determined
    c1, c2 = pair_cameras("persp", "persp")
    rng = np.random.default_rng(0)
    b = c2.center - c1.center
    n = np.cross(b, [0.0, 0.0, 1.0])
    u, v = b / np.linalg.norm(b), np.cross(n / np.linalg.norm(n), b / np.linalg.norm(b))
    X = c1.center + rng.uniform(-1, 1, (40, 1)) * u + rng.uniform(2, 4, (40, 1)) * v
    with pytest.raises(ep.Degenerate):
        ep.estimate_fundamental(c1.project(X), c2.project(X), "persp", "persp")


@pytest.mark.parametrize("k1,k2", [("persp", "persp"), ("persp", "para"), ("para", "para"),
                                   ("persp", "para6"), ("para6", "division6")])
def test_central_F_equals_essential_form(k1, k2):
    # Barreto Table 2: F = A_y^T E A_x with E = [t]x R, y = R x + t (A: back-projections)
    c1, c2, _, _ = scene(k1, k2, 10, 0)
    f = ep.fundamental_from_cameras(c1, c2, k1, k2)
    E = ep.essential(c2, c1)  # x = camera 2, y = camera 1 (left)
    A1 = c1.back_matrix(f.spec.lift1)
    A2 = c2.back_matrix(f.spec.lift2)
    assert ep.same_up_to_scale(A1.T @ E @ A2, f.F) < 1e-10


def test_sturm_closed_forms_hold():
    c_p, c_c, p1, p2 = scene("persp", "para", 50, 4)
    B = c_c.back_matrix("sturm4")
    F = ep.fundamental.sturm_persp_para_F(c_p.K, c_p.R, c_p.center, c_c.R, c_c.center, B)
    assert ep.same_up_to_scale(F, ep.fundamental_from_cameras(c_p, c_c).F) < 1e-10
    e, Hinf = ep.fundamental.epipole_H_infinity(c_p, c_c.R, c_c.center, B)
    assert ep.same_up_to_scale(skew(e) @ Hinf, F) < 1e-10
    a1, a2 = pair_cameras("affine", "affine")
    Faa = ep.fundamental.affine_affine_F(a1, a2)
    assert np.allclose(Faa[:2, :2], 0)
    assert ep.same_up_to_scale(Faa, ep.fundamental_from_cameras(a1, a2).F) < 1e-10


def test_table1_null_space_dimensions_all_views_6_lifted():
    # [B] Table 1 (experiment B-1): dim null(Ψ) with both views 6-lifted
    from core.epipolar.experiments import table1_null_dims

    dims = table1_null_dims(n=300, seed=0)
    expected = {("P-H", "P-H"): 9, ("P-H", "Hyper"): 1, ("P-H", "Parab"): 3, ("P-H", "Dist"): 3,
                ("Hyper", "Hyper"): 0, ("Hyper", "Parab"): 0, ("Hyper", "Dist"): 0,
                ("Parab", "Parab"): 1, ("Parab", "Dist"): 1, ("Dist", "Dist"): 1}
    for (a, b), d in expected.items():
        assert dims[(a, b)] == d and dims[(b, a)] == d
