"""Internals of the corner refinement (core.targets.refine) that its speed rests on: the
patch sampling map (one product of a fixed monomial basis with each local map
re-expanded about its corner) equals the local map evaluated at every sample; the local
maps' normal equations (built from cached monomial products) give the least-squares fit
of a direct solve, and so does the cached leave-one-out polynomial prediction that screens
the runaway check; the closed-form 2×2 covariance and isotropy match numpy's."""
import numpy as np
import pytest

from core.targets.refine import (_covariance, _grid_steps, _loo_predictor, _map_and_jacobian,
                                 _monomials, _neighbour_offsets, _patch_basis, _patch_map, _patch_setup,
                                 _roi, _shifted, _symmetry_sums, local_maps)


def evaluate(M, xy):
    """Image px (N, K, 2) of the maps M (N, 3, 6) at board-local points xy (N, K, 2)."""
    n, k = xy.shape[:2]
    return _map_and_jacobian(np.repeat(M, k, axis=0), xy.reshape(-1, 2))[0].reshape(n, k, 2)


def curved_grid(rows=6, cols=8, seed=0):
    """(R*C, 2) px: a grid with perspective-like and quadratic distortion, plus jitter."""
    c, r = np.meshgrid(np.arange(cols, dtype=float), np.arange(rows, dtype=float))
    x, y = 40.0 * c + 90.0, 36.0 * r + 70.0
    d = 1.0 + 0.002 * c + 0.003 * r
    px = np.stack([x / d + 0.001 * (y - 150) ** 2, y / d - 0.0004 * (x - 200) ** 2], -1)
    return px.reshape(-1, 2) + np.random.default_rng(seed).normal(0, 0.2, (rows * cols, 2))


def test_patch_map_is_the_local_map_at_every_sample():
    px = curved_grid()
    M = local_maps(px, 6, 8)
    c = np.random.default_rng(1).uniform(-0.2, 0.2, (len(M), 2))       # board-local centres
    s, k = 30.0, 14
    t = np.arange(-k - 1, k + 2, dtype=float)
    gy, gx = np.meshgrid(t, t, indexing="ij")
    off = np.stack([gx, gy], -1)
    mx, my = _patch_map(M, c, _patch_basis(off, s))                      # (P·P, N) each
    samples = c[:, None, :] + off.reshape(-1, 2)[None] / s              # (N, P·P, 2)
    truth = evaluate(M, samples)                                        # (N, P·P, 2)
    err = np.maximum(np.abs(mx - truth[..., 0].T), np.abs(my - truth[..., 1].T))
    assert err.max() < 2e-3            # px; float32 maps of ~300 px coordinates


def test_local_maps_are_the_least_squares_fit_of_their_neighbours():
    px = curved_grid(seed=2)
    rows, cols = 6, 8
    M = local_maps(px, rows, cols)
    nb, off = _neighbour_offsets(rows, cols)
    for i in (0, 13, 27, 47):                    # a grid corner, interior and edge corners
        idx = nb[i] >= 0
        m = _monomials(off[idx, 0], off[idx, 1])                        # (K, 6)
        u, v = px[nb[i][idx]].T
        # DLT rows with the denominator's constant fixed to 1, solved directly (lstsq)
        zero = np.zeros_like(m)
        A = np.block([[m, zero, -u[:, None] * m[:, :2]], [zero, m, -v[:, None] * m[:, :2]]])
        sol = np.linalg.lstsq(A, np.concatenate([u, v]), rcond=None)[0]
        pred = evaluate(M[i:i + 1], off[idx][None])[0]                 # (K, 2)
        Ms = np.concatenate([sol[:6], sol[6:12], [sol[12], sol[13], 1, 0, 0, 0]]).reshape(3, 6)
        h = m @ Ms.T
        np.testing.assert_allclose(pred, h[:, :2] / h[:, 2:], atol=1e-6)


@pytest.mark.parametrize("rows,cols", [(6, 8), (2, 5)])
def test_loo_predictor_is_the_least_squares_polynomial_of_the_neighbours(rows, cols):
    """P @ px: each corner's value at its own board position of the polynomial (quadratic;
    affine for 2 rows) fitted by lstsq to its neighbours within NB steps, itself left out."""
    px = curved_grid(rows, cols, seed=6)
    pred = _loo_predictor(rows, cols) @ px
    nb, off = _neighbour_offsets(rows, cols)
    nq = 6 if min(rows, cols) >= 3 else 3
    for i in range(rows * cols):
        idx = nb[i] >= 0
        idx[len(off) // 2] = False
        m = _monomials(off[idx, 0], off[idx, 1])[:, :nq]
        coef = np.linalg.lstsq(m, px[nb[i][idx]], rcond=None)[0]       # (nq, 2)
        np.testing.assert_allclose(pred[i], coef[2], atol=1e-8)      # the value at (0, 0)


def test_closed_form_covariance_and_isotropy_match_numpy():
    rng = np.random.default_rng(3)
    G = rng.normal(size=(20, 50, 2))
    w = rng.uniform(0.1, 1.0, 50)
    S = np.zeros((2, 5, 20))
    for j, (a, b) in enumerate(((0, 0), (0, 1), (1, 1))):
        S[0, j] = (w * G[..., a] * G[..., b]).sum(1)
        S[1, j] = (w ** 2 * G[..., a] * G[..., b]).sum(1)
    S[..., 5] = 0.0                                                     # a singular patch
    cov, ok, iso = _covariance(S)
    A = np.stack([S[0, 0], S[0, 1], S[0, 1], S[0, 2]], 1).reshape(-1, 2, 2)
    B = np.stack([S[1, 0], S[1, 1], S[1, 1], S[1, 2]], 1).reshape(-1, 2, 2)
    good = np.arange(20) != 5
    assert ok.tolist() == good.tolist()
    Ainv = np.linalg.inv(A[good])
    np.testing.assert_allclose(cov[good], 4 * Ainv @ B[good] @ Ainv, rtol=1e-9)
    ev = np.linalg.eigvalsh(A[good])
    np.testing.assert_allclose(iso[good], ev[:, 0] / ev[:, 1], rtol=1e-9)
    assert iso[5] == 0.0


def test_patches_from_the_crop_around_the_board_are_the_whole_images():
    """The patches are sampled from a float32 crop around the corners (_roi), through maps
    shifted to its origin: the same sums as from the whole image."""
    px = curved_grid(seed=4) + [300.0, 250.0]
    y, x = np.mgrid[0:800, 0:1000]
    gray = (127 + 60 * np.sin(x / 7.0) * np.cos(y / 5.0) + 0.05 * x).astype(np.uint8)
    M = local_maps(px, 6, 8)
    c = np.random.default_rng(5).uniform(-0.3, 0.3, (len(M), 2))
    k, W, basis = _patch_setup(30)
    crop, origin = _roi(gray, px, float(_grid_steps(px, 6, 8).max()))
    assert crop.shape[0] < gray.shape[0] and crop.shape[1] < gray.shape[1] and origin.min() > 0
    whole = _symmetry_sums(gray.astype(np.float32), M, c, basis, k, W)
    part = _symmetry_sums(crop, _shifted(M, origin), c, basis, k, W)
    np.testing.assert_allclose(part, whole, rtol=1e-3, atol=1e-3 * np.abs(whole).max())


def test_the_reused_crop_buffer_gives_each_image_its_own_corners():
    """The float32 crop and the noise filter's output reuse one buffer per thread
    (_scratch): refining a large image, then a smaller one, then the first again gives the
    first image's corners and σ exactly, and the second's are those of a fresh run."""
    from core.targets import refine

    y, x = np.mgrid[0:900, 0:1100]
    big = (127 + 60 * np.sin(x / 7.0) * np.cos(y / 5.0)).astype(np.uint8)
    small = np.ascontiguousarray(big[:400, :500][::-1])
    grid_big = (curved_grid(seed=1) + [400.0, 300.0]).reshape(6, 8, 2)
    grid_small = (curved_grid(seed=2) + [20.0, 20.0]).reshape(6, 8, 2)
    first = refine.refine_grid(big, grid_big)
    second = refine.refine_grid(small, grid_small)
    again = refine.refine_grid(big, grid_big)
    refine._SCRATCH.__dict__.clear()                  # a fresh thread's state
    fresh = refine.refine_grid(small, grid_small)
    for a, b in ((first, again), (second, fresh)):
        np.testing.assert_array_equal(a.pixels, b.pixels)
        np.testing.assert_array_equal(a.sigma_px, b.sigma_px)
