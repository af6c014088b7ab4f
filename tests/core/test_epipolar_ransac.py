"""LO-RANSAC around the lifted-F estimators (issue 7 item 6): outlier rejection per pair
type, with the error measured as a distance to the epipolar curves in pixels."""
import threading

import numpy as np
import pytest

from core import epipolar as ep
from core.jobs import Cancelled
from core.epipolar.synthetic import add_noise, add_outliers, pair_cameras, sample_scene

SIGMA = 0.3


def noisy_pair(k1, k2, n, frac, seed):
    c1, c2 = pair_cameras(k1, k2)
    rng = np.random.default_rng(seed)
    _, (p1, p2) = sample_scene([c1, c2], n, rng)
    q1, q2 = add_noise(p1, SIGMA, rng), add_noise(p2, SIGMA, rng)
    q1, q2, out = add_outliers(q1, q2, frac, rng, [c1.image_size, c2.image_size])
    return c1, c2, p1, p2, q1, q2, out


def assert_consensus(res, q1, q2, out, p1, p2, clean_rms, accepted=0.1, kept=0.9):
    """> ``kept`` of the true inliers kept, < ``accepted`` of the outliers accepted (random
    points do fall on epipolar curves: 1–2 of 30 here), and the F explains the noise-free
    correspondences to ``clean_rms`` px."""
    assert np.mean(res.inliers[~out]) > kept
    assert np.mean(res.inliers[out]) < accepted
    e = ep.epipolar_residuals(res.fundamental, p1[~out], p2[~out])[2]
    assert np.sqrt(np.mean(e ** 2)) < clean_rms


# 30 % outliers for every pair type; 6-lifted para6/division6 views are searched through
# their 4-lift proxy, hyperbolic views through a division-model 4-lift proxy (11-point
# samples instead of 35: 0.7^35 ≈ 4e-6 would need ~10^6 samples)
@pytest.mark.parametrize("k1,k2", [("persp", "persp"), ("affine", "affine"), ("persp", "affine"),
                                   ("persp", "para"), ("affine", "para"), ("para", "para"),
                                   ("persp", "division"), ("para", "division"),
                                   ("division", "division"), ("persp", "para6"),
                                   ("para", "persp"), ("persp", "division6"),
                                   ("para6", "para6"), ("para6", "division6"),
                                   ("division6", "division6"), ("persp", "hyper"),
                                   ("hyper", "persp")])
def test_ransac_recovers_F_with_30_percent_outliers(k1, k2):
    c1, c2, p1, p2, q1, q2, out = noisy_pair(k1, k2, 100, 0.3, 0)
    res = ep.ransac_fundamental(q1, q2, k1, k2, threshold=3 * SIGMA, confidence=0.99, seed=1)
    assert_consensus(res, q1, q2, out, p1, p2, clean_rms=SIGMA)


@pytest.mark.slow
def test_ransac_hyperbolic_leaves_out_wrong_matches_the_structured_fit_bends_to():
    # in this scene two wrong matches far out in the hyperbolic image lie within the proxy's
    # threshold and the 13 parameters fit them exactly (leverage ≈ 1, clean rms 0.66 px);
    # the leave-one-out test on the structured fit drops them
    c1, c2, p1, p2, q1, q2, out = noisy_pair("persp", "hyper", 100, 0.3, 3)
    res = ep.ransac_fundamental(q1, q2, "persp", "hyper", threshold=3 * SIGMA, confidence=0.99,
                                seed=1)
    assert_consensus(res, q1, q2, out, p1, p2, clean_rms=SIGMA)


def test_ransac_reports_progress_and_honours_cancel():
    _, _, _, _, q1, q2, _ = noisy_pair("persp", "para", 100, 0.3, 0)
    calls = []
    res = ep.ransac_fundamental(q1, q2, "persp", "para", threshold=1.0, confidence=0.9999,
                                progress=lambda d, t, m: calls.append((d, t, m)))
    assert calls and all(t == 20000 for _, t, _ in calls) and "inliers" in calls[-1][2]
    assert res.iterations >= calls[-1][0]
    ev = threading.Event()
    ev.set()
    with pytest.raises(Cancelled):
        ep.ransac_fundamental(q1, q2, "persp", "para", cancel=ev)


def test_estimate_pair_api_for_the_gui():
    c1, c2, p1, p2, q1, q2, out = noisy_pair("para", "persp", 80, 0.3, 2)
    est = ep.estimate_pair(q1, q2, ("para", "persp"), ransac=True, threshold=1.0)
    s = est.summary()
    assert s["shape"] == [4, 3] and s["n"] == 80
    assert abs(s["n_inliers"] - int((~out).sum())) <= 3
    assert s["rms_px"] < 1.0
    assert len(s["epipoles1"]) == 2 and len(s["epipoles2"]) == 1


@pytest.mark.parametrize("k1,k2", [("affine", "para"), ("persp", "para"), ("para", "para")])
def test_ransac_consensus_holds_over_scenes_and_sampling_seeds(k1, k2):
    # the claim of the test above, over 4 scenes × 2 sampling seeds: the search must not
    # depend on one lucky draw (before the non-minimal local optimisation, 8 of 126 such
    # runs stopped in a consensus that two wrong matches bend, and which runs failed
    # changed with the BLAS kernels)
    for scene in range(4):
        c1, c2, p1, p2, q1, q2, out = noisy_pair(k1, k2, 100, 0.3, scene)
        for seed in (1, 2):
            res = ep.ransac_fundamental(q1, q2, k1, k2, threshold=3 * SIGMA, confidence=0.99,
                                        seed=seed)
            assert_consensus(res, q1, q2, out, p1, p2, clean_rms=SIGMA)
