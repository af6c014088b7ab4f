"""The distortion centre's covariance pieces (core/selfcal/radial_covariance.py and the
refinement's helpers): the points' noise estimated from the residuals, the perturbation
bootstrap, the design effect of shared corners; on simulated boards (6 views, consecutive
pairs: every inner corner is in two matches)."""
from functools import lru_cache

import numpy as np

from core.selfcal.radial_covariance import bootstrap_covariance, design_effect
from core.selfcal.radial_refine import independent_covariance, point_noise, refine_central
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


def test_bootstrap_is_zero_without_noise_and_scales_with_it():
    sd = {n: np.sqrt(np.diag(bootstrap_covariance(_fit(3, n), draws=12))) for n in (0.1, 0.4)}
    zero = np.sqrt(np.diag(bootstrap_covariance(_fit(3, 0.0), draws=4)))
    assert np.all(zero < 0.02 * sd[0.1])
    ratio = sd[0.4] / sd[0.1]
    assert np.all((2.5 < ratio) & (ratio < 6.0)), ratio      # 4 nominal, 12 draws: ±20 % each


def test_shared_corners_make_the_design_effect_exceed_one():
    """Each inner corner enters two matches and a residual carries two points' noise:
    the bootstrap's centre covariance exceeds that of as many independent residuals,
    averaged over seeds (one seed's 16 draws scatter ±25 %)."""
    ks = []
    for seed in (0, 1, 2):
        ref = _fit(seed, 0.3)
        boot = bootstrap_covariance(ref, draws=16, seed=seed)
        assert independent_covariance(ref) is not None
        ks.append(design_effect(ref, boot))
    assert 1.1 < np.mean(ks) < 6.0, ks
