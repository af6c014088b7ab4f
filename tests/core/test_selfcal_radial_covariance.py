"""The distortion centre's covariance pieces (core/selfcal/radial_covariance.py and the
refinement's helpers): the points' noise estimated from the residuals, its first-order
propagation to the centre, the design effect of shared corners; on simulated boards (6 views, consecutive
pairs: every inner corner is in two matches)."""
from functools import lru_cache

import numpy as np

from core.selfcal.radial_covariance import design_effect, noise_covariance
from core.selfcal.radial_refine import point_noise, refine_central
from core.sim.plane_boards import board_corners, consecutive_pairs
from core.sim.plane_views import radial_camera

SIZE = (1024, 768)


@lru_cache(maxsize=None)
def _fit(seed, noise, views=6):
    cam, fr = radial_camera("fisheye", SIZE, (3.0, -2.0))
    pairs = consecutive_pairs(board_corners(cam, fr, views, seed=seed, noise_px=noise))
    return refine_central(pairs, None, fr.centre, radius_px=700.0, max_nfev=100)


def test_point_noise_recovers_the_simulated_noise():
    """Residuals standardised by each one's predicted deviation (both points, through
    the transfer) give the points' σ per coordinate, not the residuals' RMS (which mixes
    both points' noise): within 20 % for three seeds and two noise levels (≈ 250
    residual pairs each: the MAD's sampling error is ≈ 7 %)."""
    for seed in (0, 1, 2):
        for noise in (0.2, 0.6):
            ref = _fit(seed, noise)
            est = point_noise(ref)
            assert abs(est / noise - 1.0) < 0.2, (seed, noise, est)
            assert ref.rms_px > 1.2 * est              # a residual carries more than one point's noise


def test_noise_covariance_is_zero_without_noise_and_scales_with_it():
    """First order: the centre's covariance under the points' noise is ∝ σ̂² (the same
    draws, the same geometry), zero without noise; its naive counterpart ∝ the score²."""
    cov = {n: noise_covariance(_fit(3, n)) for n in (0.0, 0.1, 0.4)}
    sd = {n: np.sqrt(np.diag(c[0])) for n, c in cov.items()}
    assert np.all(sd[0.0] < 0.02 * sd[0.1])
    ratio = sd[0.4] / sd[0.1]
    assert np.all((3.0 < ratio) & (ratio < 5.3)), ratio      # 4 nominal; σ̂ within 20 % each
    assert np.all(np.linalg.eigvalsh(cov[0.4][1]) > 0)


def test_design_effect_is_of_order_one_and_follows_the_noise_model():
    """κ compares two covariances of the same local fit: it does not depend on the noise
    level (both scale with it; the geometry fixed), and a shared corner enters its two
    matches with opposite signs (+ in the match where it is the second point, through
    the transfer in the other), so κ may fall either side of 1 — but not far."""
    for seed in (0, 1):
        k = [design_effect(_fit(seed, n)) for n in (0.1, 0.3)]
        assert all(x is not None and 0.3 < x < 3.0 for x in k), (seed, k)
        assert abs(k[0] / k[1] - 1.0) < 0.25, (seed, k)
