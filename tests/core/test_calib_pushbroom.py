"""Plane-based linear pushbroom calibration (core.calib.pushbroom) on the simulator.

Guards: exact intrinsics and poses without noise, with the track normal to the imaged
plane and squinted; accuracy at σ = 0.3 px; a track along v; wrong matches; the clear
refusals (not a pushbroom, too few grids, a 3D target).
"""
from __future__ import annotations

import numpy as np
import pytest

from core.calib.degeneracy import DegenerateConfiguration
from core.calib.pushbroom import calibrate_pushbroom, track_coordinate
from core.sim.scenes import dense_scene


def grids_of(ms, swap=False):
    out = []
    for im in ms.accepted():
        px, X = im.active()
        out.append((im.image_id, px[:, ::-1] if swap else px, X))
    return out


def true_poses(truth):
    """Grid → camera-frame poses of the simulator's pushbroom (origin at its start)."""
    return truth["R"], truth["t"] - np.array(truth["camera"].start)


@pytest.mark.parametrize("seed,squint", [(0, 0.0), (1, 0.0), (2, 30.0), (3, -45.0)])
def test_exact_without_noise(seed, squint):
    ms, truth = dense_scene("pushbroom", K=6, seed=seed, camera_opts={"squint_deg": squint})
    cam = truth["camera"]
    pb = calibrate_pushbroom(grids_of(ms))
    assert pb.track == 0
    assert pb.fy == pytest.approx(cam.fy, rel=1e-9) and pb.cy == pytest.approx(cam.cy, abs=1e-7)
    np.testing.assert_allclose(pb.velocity, cam.step, atol=1e-12)
    R, t = true_poses(truth)
    assert np.abs(pb.R - R).max() < 1e-9 and np.abs(pb.t - t).max() < 1e-8
    assert pb.spread_px < 1e-8


def test_noise_degrades_gracefully():
    sigma = 0.3
    ms, truth = dense_scene("pushbroom", K=8, seed=4, noise_px=sigma)
    cam = truth["camera"]
    pb = calibrate_pushbroom(grids_of(ms))
    assert pb.spread_px == pytest.approx(sigma, rel=0.1)
    assert pb.fy == pytest.approx(cam.fy, rel=5e-3) and abs(pb.cy - cam.cy) < 1.0
    np.testing.assert_allclose(pb.velocity, cam.step, atol=2e-3 * np.linalg.norm(cam.step))
    R, _ = true_poses(truth)
    assert np.abs(pb.R - R).max() < 0.01


@pytest.mark.slow
def test_track_along_v_and_wrong_matches():
    """The track may be either pixel axis; 10 % of the matches moved 5–50 px change the
    fit by no more than the noise."""
    ms, truth = dense_scene("pushbroom", K=8, seed=5, noise_px=0.3, outliers=0.1)
    grids = grids_of(ms, swap=True)
    assert track_coordinate(grids) == 1
    pb = calibrate_pushbroom(grids)
    assert pb.track == 1 and pb.spread_px < 0.4
    assert pb.fy == pytest.approx(truth["camera"].fy, rel=1e-2)


def test_refusals():
    ms, _ = dense_scene("pinhole", K=6, seed=0)
    grids = grids_of(ms)
    assert track_coordinate(grids) is None
    with pytest.raises(DegenerateConfiguration, match="not a linear pushbroom"):
        calibrate_pushbroom(grids)
    pb_grids = grids_of(dense_scene("pushbroom", K=6, seed=0)[0])
    with pytest.raises(DegenerateConfiguration, match="at least 3"):
        calibrate_pushbroom(pb_grids[:2])
    lifted = [(i, px, X + [0, 0, 0.1 * k]) for k, (i, px, X) in enumerate(pb_grids)]
    with pytest.raises(DegenerateConfiguration, match="planar"):
        calibrate_pushbroom(lifted)
