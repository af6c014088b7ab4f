"""Projection uncertainty against the simulator: the predicted σ of a pixel's projection
agrees with the spread of re-calibrations over independent noise draws, for a
parametric model (camera-frame point, poses marginalised, and the boards' frame) and for
the smooth generic model (the boards' frame, mrcal's method: the spline's gauge)."""
from __future__ import annotations

import numpy as np
import pytest

from core.calib.bundle_uncertainty import (bundle_covariance, frames_covariance,
                                           frames_uncertainty, spline_covariance)
from core.calib.parametric import Observations, bundle_reprojection, calibrate_parametric
from core.calib.spline import spline_from_model
from core.calib.spline_bundle import bundle_spline
from core.calib.uncertainty import projection_covariance
from core.matches import ImageMatches, MatchSet
from core.sim import make_camera, observe_sparse, planar_grid, random_poses

NOISE_PX = 0.3
DRAWS = 40
SMOOTHNESS = 0.1


def board_scene(camera, n=10, seed=2):
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(camera, pts, n, seed=seed)
    return ids, pts, R, t


def draw(camera, scene, seed, max_deg=70.0):
    """(MatchSet, Observations, indices of its images in the scene) of one noisy
    observation, the corners beyond ``max_deg`` off the axis left out (the fisheye model
    images nothing past its θ_max: at that edge a fit stalls, and the draws with it)."""
    ids, pts, R, t = scene
    sim = observe_sparse(camera, ids, pts, R, t, noise_px=NOISE_PX, seed=seed).matches
    ms = MatchSet(sim.target, sim.image_size)
    for im in sim.images.values():
        k = int(im.image_id[4:])
        X = im.points @ R[k].T + t[k]
        keep = np.degrees(np.arctan2(np.linalg.norm(X[:, :2], axis=1), X[:, 2])) < max_deg
        if keep.sum() >= 12:
                ms.add_image(ImageMatches.new(im.image_id, im.pixels[keep], im.point_ids[keep],
                                          im.points[keep]))
    obs = Observations.from_matches(ms, weighted=False)
    return ms, obs, np.array([int(i[4:]) for i in obs.image_ids])


def query_points(camera, R, t, step=40, max_deg=60.0):
    """Camera-frame points (N, 3) on the rays of sample pixels within ``max_deg`` of the
    axis (where the boards were, see :func:`draw`), at the boards' median distance."""
    w, h = camera.image_size
    uu, vv = np.meshgrid(np.arange(step / 2, w, step), np.arange(step / 2, h, step))
    o, d = camera.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
    X = o + np.median(np.linalg.norm(t, axis=1)) * d
    with np.errstate(invalid="ignore"):
        inside = np.degrees(np.arccos(np.clip(d[:, 2], -1, 1))) < max_deg
    return X[inside]


def fixed_to_boards(X, R, t):
    """(K, N, 3): X (N, 3) in each board's frame."""
    return np.einsum("kij,kni->knj", R, X[None] - t[:, None])


def through_frames(x, R, t):
    """Mean over the boards of x (K, N, 3) mapped by the poses R, t: (N, 3)."""
    return np.mean(np.einsum("kij,knj->kni", R, x) + t[:, None], axis=0)


def rms_spread(q):
    """(N,) √ of the mean squared distance of draws q (D, N, 2) from their mean."""
    return np.sqrt(np.mean(np.sum((q - q.mean(axis=0)) ** 2, axis=-1), axis=0))


def predicted(S):
    return np.sqrt(np.trace(S, axis1=1, axis2=2))


def check_ratio(pred, emp, tol=0.3):
    ok = np.isfinite(pred) & np.isfinite(emp)
    assert ok.mean() > 0.9
    ratio = pred[ok] / emp[ok]
    print(f"predicted / empirical σ: median {np.median(ratio):.3f}, "
          f"range {ratio.min():.3f}-{ratio.max():.3f} over {len(ratio)} points")
    assert abs(np.median(ratio) - 1) < tol, np.median(ratio)
    assert np.mean(np.abs(ratio - 1) < tol) > 0.8, ratio


@pytest.fixture(scope="module")
def spline_draws():
    """A fisheye camera seen on the same boards in DRAWS noise draws, each calibrated as
    core.calib.spline does: the parametric start (fisheye) fitted, a 7-knot spline on it
    with zero correction, the spline's bundle adjustment."""
    fish = make_camera("fisheye", image_size=(640, 480), seed=1)
    scene = board_scene(fish)
    fits = []
    for j in range(DRAWS):
        _ms, obs, k = draw(fish, scene, 100 + j)
        start = bundle_reprojection(fish, obs, scene[2][k], scene[3][k])
        m0 = spline_from_model(start.model, fish.image_size, 7, obs.pixels)
        m, R1, t1, _ = bundle_spline(m0, obs, start.R, start.t, smoothness=SMOOTHNESS)
        fits.append((m, R1, t1, obs, k))
    return fish, scene, fits


def test_spline_projection_sigma_matches_the_spread_over_noise_draws(spline_draws):
    truth, (_i, _p, R, t), fits = spline_draws
    k = fits[0][4]
    assert all(np.array_equal(f[4], k) for f in fits)
    X = query_points(truth, R[k], t[k])
    x = fixed_to_boards(X, R[k], t[k])
    q = np.stack([m.project(through_frames(x, R1, t1)) for m, R1, t1, _o, _k in fits])
    m0, R0, t0, obs0, _ = fits[0]
    cov = spline_covariance(m0, obs0, R0, t0, SMOOTHNESS)
    assert cov.sigma == pytest.approx(NOISE_PX, rel=0.15)
    assert 6 * len(k) < cov.p_eff < cov.n_model + 6 * len(k)        # the penalty fixes some
    check_ratio(predicted(frames_covariance(m0, cov, R0, t0, X)), rms_spread(q))
    # the base held fixed, the spread is under-predicted (the start's own noise is missed)
    fixed = spline_covariance(m0, obs0, R0, t0, SMOOTHNESS, with_start=False)
    assert np.median(predicted(frames_covariance(m0, fixed, R0, t0, X)) / rms_spread(q)) < 0.9


def test_spline_uncertainty_map_is_the_frames_covariance_on_a_grid(spline_draws):
    _truth, _scene, fits = spline_draws
    m0, R0, t0, obs0, _ = fits[0]
    cov = spline_covariance(m0, obs0, R0, t0, SMOOTHNESS)
    u = frames_uncertainty(m0, cov, R0, t0, step=64, distance=10.0)
    assert u.std_px.shape == (len(u.v), len(u.u)) == (7, 10)
    uu, vv = np.meshgrid(u.u, u.v)
    o, d = m0.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
    want = predicted(frames_covariance(m0, cov, R0, t0, o + 10.0 * d)).reshape(uu.shape)
    assert np.array_equal(np.isnan(want), np.isnan(u.std_px))
    assert np.allclose(u.std_px[np.isfinite(want)], want[np.isfinite(want)])
    assert np.all(u.worst_px[np.isfinite(want)] <= u.std_px[np.isfinite(want)] + 1e-12)
    # where no board reached the model is less certain than where the boards were
    edges = (np.append(u.v - 32, u.v[-1] + 32), np.append(u.u - 32, u.u[-1] + 32))
    seen = np.histogram2d(obs0.pixels[:, 1], obs0.pixels[:, 0], bins=edges)[0] > 0
    fin = np.isfinite(u.std_px)
    assert np.median(u.std_px[fin & ~seen]) > 1.2 * np.median(u.std_px[fin & seen])


@pytest.fixture(scope="module")
def parametric_draws():
    cam = make_camera("fisheye", image_size=(640, 480), seed=3)
    scene = board_scene(cam, seed=4)
    fits = []
    for j in range(DRAWS):
        ms, obs, k = draw(cam, scene, 300 + j)
        fits.append((calibrate_parametric(ms, "fisheye", init_model=cam, weighted=False), obs, k))
    return cam, scene, fits


def test_parametric_projection_sigma_matches_the_spread_over_noise_draws(parametric_draws):
    cam, (_i, _p, R, t), fits = parametric_draws
    k = fits[0][2]
    X = query_points(cam, R[k], t[k])
    cal0, obs0, _ = fits[0]
    # a camera-frame point, the intrinsics' marginal covariance (the recorded one)
    q = np.stack([c.model.project(X) for c, _o, _k in fits])
    S = projection_covariance(cal0.model, cal0.record.covariance, X)
    check_ratio(predicted(S), rms_spread(q))
    # the point fixed to the boards, the whole bundle's covariance
    x = fixed_to_boards(X, R[k], t[k])
    q = np.stack([c.model.project(through_frames(x, c.R, c.t)) for c, _o, _k in fits])
    cov = bundle_covariance(cal0.model, obs0, cal0.R, cal0.t)
    assert cov.sigma == pytest.approx(cal0.record.sigma_px, rel=1e-3)
    check_ratio(predicted(frames_covariance(cal0.model, cov, cal0.R, cal0.t, X)), rms_spread(q))
