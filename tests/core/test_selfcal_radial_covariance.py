"""The centre's covariance propagated from the matched points' noise
(core/selfcal/radial_covariance.py), on a least-squares problem whose covariance is
known: the centre as the mean of points that all measure it, some points used by
several matches."""
import numpy as np

from core.selfcal.radial_covariance import centre_covariance


def _mean_fit(points, uses):
    """The residuals, Jacobian and point derivatives of c = mean of points[uses] (2-D):
    rows (u, v) per use, f = point - c."""
    p = points[uses]
    c = p.mean(axis=0)
    n = len(uses)
    f = np.concatenate([p[:, 0] - c[0], p[:, 1] - c[1]])
    J = np.zeros((2 * n, 2))
    J[:n, 0] = J[n:, 1] = -1.0
    D = np.zeros((2 * n, 2))
    D[:n, 0] = D[n:, 1] = 1.0
    pts = np.concatenate([p, p])[:, None, :]
    return c, f, J, D, pts


def test_shared_points_enter_the_covariance_and_it_matches_the_scatter():
    rng = np.random.default_rng(5)
    truth = np.tile([30.0, 40.0], (60, 1))                                # 60 measurements of c
    uses = np.concatenate([np.arange(60), np.repeat(np.arange(20), 3)])   # 20 points used 4 times
    sigma = 0.5
    est, cov = [], []
    for _ in range(400):
        pts = truth + sigma * rng.standard_normal(truth.shape)
        c, f, J, D, p = _mean_fit(pts, uses)
        est.append(c)
        cov.append(centre_covariance(f, J, len(f), 2, D, p, loss_scale=1e6))
    est, cov = np.array(est), np.array(cov)
    # each point's weight is its number of uses: var = σ² Σ n_m² / N² per axis
    n_m = np.bincount(uses)
    exact = sigma ** 2 * np.sum(n_m ** 2) / len(uses) ** 2
    independent = sigma ** 2 / len(uses)             # what treating every match as independent gives
    assert exact > 1.8 * independent
    mean_cov = cov.mean(axis=0)
    assert np.allclose(np.diag(mean_cov), exact, rtol=0.15)
    assert abs(mean_cov[0, 1]) < 0.1 * exact
    assert np.allclose(est.var(axis=0, ddof=1) / exact, 1.0, atol=0.25)    # 400 draws: ±7 % sampling


def test_noise_free_points_give_zero_and_singular_systems_none():
    _, f, J, D, p = _mean_fit(np.tile([30.0, 40.0], (10, 1)), np.arange(10))
    assert np.allclose(centre_covariance(f + 0.0, J, len(f), 2, D, p, 1.0), 0.0)   # residuals as fitted
    assert centre_covariance(f, np.zeros_like(J), len(f), 2, D, p, 1.0) is None
