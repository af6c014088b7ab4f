"""core.sfm.motion.nullity: null-space dimension and the full right basis Vt (n, n) of tall
systems (the thin SVD it uses) and of systems with fewer rows than columns."""
import numpy as np
import pytest

from core.sfm.motion import nullity


@pytest.mark.parametrize("rows,rank", [(600, 8), (600, 6), (5, 5), (9, 7)])
def test_null_space_and_basis(rows, rank):
    rng = np.random.default_rng(rows + rank)
    n = 9
    A = rng.normal(size=(rows, rank)) @ rng.normal(size=(rank, n))     # rank-deficient
    k, s, Vt = nullity(A)
    assert k == n - rank
    assert s.shape == (n,) and Vt.shape == (n, n)
    np.testing.assert_allclose(Vt @ Vt.T, np.eye(n), atol=1e-12)      # a complete basis
    null = Vt[rank:]                                                    # the null directions
    assert np.abs(A @ null.T).max() < 1e-9 * np.abs(A).max()
    assert np.all(s[rank:] <= 1e-8 * s[0]) and s[rank - 1] > 1e-8 * s[0]
