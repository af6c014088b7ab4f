"""Linear solvers inside LO-RANSAC (docs/algorithms.md §4.5, issue item 6): 10% wrong matches
do not spoil the initialisation, and the flagged pixels are the planted ones."""

import numpy as np
import pytest

from core.calib import DegenerateConfiguration, ransac
from core.calib.ransac import linear_ransac
from core.sim.truth import make_truth, pose_errors


@pytest.mark.parametrize("method,camera,planar,K", [
    ("noncentral_planar", "rig", True, 3), ("axial_planar", "stereo", True, 3),
    ("central_planar", "central", True, 4), ("axial_3d", "axial", False, 3),
    ("central_3d", "central", False, 2)])
def test_ten_percent_outliers(method, camera, planar, K):
    n = 200
    tr = make_truth(camera, K=K, n=n, planar=planar, seed=5)
    rng = np.random.default_rng(1)
    bad = rng.choice(n, n // 10, replace=False)
    Q = tr.Q.copy()
    Q[rng.integers(0, K, len(bad)), bad, :2] += (rng.uniform(0.3, 1.0, (len(bad), 2))
                                                 * rng.choice([-1, 1], (len(bad), 2)))
    res, inl = linear_ransac(method, list(Q), threshold=0.01, seed=0)
    assert max(pose_errors(res.R, res.t, tr.R, tr.t)) < 1e-8
    assert set(np.flatnonzero(~inl)) == set(bad)


def test_generic_ransac_line():
    rng = np.random.default_rng(0)
    x = rng.uniform(-1, 1, 100)
    y = 2 * x + 0.5
    y[:15] += rng.uniform(1, 3, 15)

    def fit(idx):
        A = np.column_stack([x[idx], np.ones(len(idx))])
        return np.linalg.lstsq(A, y[idx], rcond=None)[0]

    model, inl = ransac(100, 2, fit, lambda m: np.abs(m[0] * x + m[1] - y), 1e-6, seed=1)
    np.testing.assert_allclose(model, [2.0, 0.5], atol=1e-12)
    assert inl.sum() == 85 and not inl[:15].any()
    with pytest.raises(DegenerateConfiguration):
        ransac(1, 2, fit, lambda m: np.zeros(1), 1.0)
