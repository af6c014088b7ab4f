"""The per-corner uncertainty used as a weight by the parametric bundle adjustment:
corners with a larger (and truthfully reported) σ count less, unstable ones not at all,
and the estimate is closer to the simulator's truth than the unweighted one."""
import numpy as np
import pytest

from core.calib.parametric import calibrate_parametric
from core.matches import FLAG_UNSTABLE, ImageMatches, MatchSet, observation_weights
from core.sim import make_camera, planar_grid, random_poses


def scene(camera, n_grids, seed, sigma_good=0.05, sigma_bad=1.0, bad_fraction=0.25,
          gross=None):
    """Corners with noise of a known per-corner σ: ``bad_fraction`` of them at
    ``sigma_bad``, the rest at ``sigma_good``; ``gross`` (px): one corner per image moved
    that far and flagged unstable. Returns (MatchSet, true pixels {id: (N, 2)}, R, t)."""
    ids, X = planar_grid(9, 6, 0.1)
    R, t = random_poses(camera, X, n_grids, seed=seed, min_visible=1.0)
    rng = np.random.default_rng(seed + 1000)
    ms = MatchSet(target="sim", image_size=camera.image_size)
    truth = {}
    for k in range(n_grids):
        q = camera.project(X @ R[k].T + t[k])
        ok = np.isfinite(q).all(axis=1) & camera.in_image(q)
        q, n = q[ok], int(ok.sum())
        sigma = np.where(rng.random(n) < bad_fraction, sigma_bad, sigma_good)
        obs = q + sigma[:, None] * rng.standard_normal(q.shape)
        flags = np.zeros(n, np.uint8)
        if gross is not None:
            obs[n // 2] += gross
            flags[n // 2] = FLAG_UNSTABLE
        iid = f"grid{k:02d}"
        truth[iid] = q
        ms.add_image(ImageMatches.new(iid, obs, ids[ok], X[ok], sigma_px=sigma,
                                      point_flags=flags))
    return ms, truth


def truth_error(cal, ms, truth):
    """RMS px between the calibration's prediction of every corner and the noise-free
    corner (the fitted poses, the fitted model)."""
    e = []
    for iid, q in truth.items():
        R, t = cal.pose(iid)
        e.append(cal.model.project(ms[iid].points @ R.T + t) - q)
    e = np.concatenate(e)
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))


@pytest.mark.parametrize("camera_type,model", [("pinhole", "pinhole"), ("fisheye", "fisheye")])
def test_weights_from_sigma_bring_the_fit_closer_to_the_truth(camera_type, model):
    cam = make_camera(camera_type, seed=5)
    ratios = []
    for seed in (11, 12, 13):
        ms, truth = scene(cam, 8, seed)
        weighted = truth_error(calibrate_parametric(ms, model), ms, truth)
        plain = truth_error(calibrate_parametric(ms, model, weighted=False), ms, truth)
        ratios.append(weighted / plain)
    # noisy corners weigh (0.05 / 1.0 → clipped to) 1/4 in the residual: the estimate
    # improves on every seed, and clearly so on their median
    assert max(ratios) < 1.0 and np.median(ratios) < 0.8, ratios


def test_unstable_corners_are_left_out_of_the_fit():
    cam = make_camera("fisheye", seed=5)
    ms, truth = scene(cam, 8, 21, bad_fraction=0.0, gross=np.array([15.0, -10.0]))
    cal = calibrate_parametric(ms, "fisheye")
    plain = calibrate_parametric(ms, "fisheye", weighted=False)
    assert truth_error(cal, ms, truth) < 0.1          # noise 0.05 px: the gross ones ignored
    assert truth_error(plain, ms, truth) > 2 * truth_error(cal, ms, truth)
    for iid, im in ms.images.items():
        unstable = (im.point_flags & FLAG_UNSTABLE) != 0
        assert not cal.used[iid][unstable].any() and cal.used[iid][~unstable].all()


def test_unknown_sigma_is_the_unweighted_fit():
    cam = make_camera("pinhole", seed=5)
    ms, truth = scene(cam, 6, 31)
    for im in ms.images.values():
        im.sigma_px[:] = np.nan
    a = calibrate_parametric(ms, "pinhole")
    b = calibrate_parametric(ms, "pinhole", weighted=False)
    np.testing.assert_allclose(a.model.params(), b.model.params(), rtol=1e-9, atol=1e-9)


def test_generic_chain_leaves_unstable_corners_out_and_weights_the_rest():
    from core.calib.chain import _table_weights, calibrate_generic
    from core.calib.pixels import build_pixel_table
    from core.sim.scenes import errors, sparse_scene
    ms, truth = sparse_scene("pinhole", K=6, seed=0)
    clean = np.median(errors(calibrate_generic(ms, "central", robust=False), ms, truth)["angle"])
    bad = ms.copy()
    rng = np.random.default_rng(3)
    for im in bad.images.values():
        k = rng.choice(len(im), 3, replace=False)
        im.pixels[k] += rng.uniform(8, 15, (3, 2))
        im.point_flags[k] |= FLAG_UNSTABLE
        im.sigma_px[:] = np.where(np.arange(len(im)) % 2 == 0, 0.1, 0.2)
    cal = calibrate_generic(bad, "central", robust=False)
    for iid, im in bad.images.items():
        assert not cal.used[iid][(im.point_flags & FLAG_UNSTABLE) != 0].any()
    assert np.median(errors(cal, bad, truth)["angle"]) < 2 * clean + 1e-3
    # the table's weights: 1/σ relative to the image's median σ at each grid's own corners
    grids = [(i, im.pixels, im.points) for i, im in bad.images.items()]
    table = build_pixel_table(grids, mode="interpolate")
    W = _table_weights(table, bad)
    index = {tuple(p): i for i, p in enumerate(np.round(table.pixels, 6))}
    for k, im in enumerate(bad.images.values()):
        p = [index[tuple(q)] for q in np.round(im.pixels, 6)]
        w = observation_weights(im)
        stable = w > 0
        np.testing.assert_allclose(W[k, p][stable], w[stable])
        assert len(np.unique(w[stable])) == 2          # the two σ levels, distinct weights
    assert (W[table.interpolated] == 1).all()
