"""core/sfm/matching.py: the generic epipolar residual, the RANSAC filter and tracks."""
import cv2
import numpy as np
import pytest

from core.sfm.match_edits import AUTO, MANUAL, OUTLIER, PairMatches
from core.sfm.motion import angular_residuals, relative_motion
from core.sfm.reconstruct import Tracks, reconstruct
from core.sfm.matching import filter_matches, pixel_angle, ray_residuals, tracks_from_pairs
from core.sim import make_camera

MOTION_R = cv2.Rodrigues(np.array([0.03, -0.2, 0.02]))[0]
MOTION_T = np.array([2.5, 0.2, 0.4])


def pair(type1, type2, n=150, seed=0):
    """Two simulated cameras and n points seen by both: (cam1, cam2, px1, px2), X1 = R X2 + t."""
    c1, c2 = make_camera(type1, seed=1), make_camera(type2, seed=2)
    rng = np.random.default_rng(seed)
    X1 = rng.uniform([-4, -3, 9], [4, 3, 16], size=(6 * n, 3))
    X2 = (X1 - MOTION_T) @ MOTION_R
    p1, p2 = c1.project(X1), c2.project(X2)
    ok = (np.isfinite(p1).all(1) & np.isfinite(p2).all(1) & c1.in_image(p1, margin=2)
          & c2.in_image(p2, margin=2))
    assert ok.sum() >= n
    return c1, c2, p1[ok][:n], p2[ok][:n]


@pytest.mark.parametrize("types", [("pinhole", "fisheye"), ("stereo", "pinhole"), ("rig", "fisheye"),
                                   ("rig", "stereo")])
def test_residual_is_zero_for_true_matches_of_any_camera_pair(types):
    c1, c2, p1, p2 = pair(*types)
    res = ray_residuals(c1, c2, p1, p2, MOTION_R, MOTION_T)
    assert np.all(res < 1e-5), res.max()


def test_residual_is_about_the_pixel_displacement():
    c1, c2, p1, p2 = pair("pinhole", "fisheye")
    rng = np.random.default_rng(4)
    shift = rng.normal(size=p2.shape)
    shift *= 3.0 / np.linalg.norm(shift, axis=1, keepdims=True)
    res = ray_residuals(c1, c2, p1, p2 + shift, MOTION_R, MOTION_T)
    assert np.all(res <= 3.0 * 1.3)           # never more than the displacement (+ slack)
    assert np.median(res) > 0.5               # and of its order (only its epipolar part counts)
    far = ray_residuals(c1, c2, p1, p2 + 40 * shift, MOTION_R, MOTION_T)
    assert np.mean(far > 5) > 0.8


def test_pixel_angle_is_the_focal_length_of_a_pinhole():
    cam = make_camera("pinhole", seed=None)
    ang = pixel_angle(cam, np.array([[cam.cx, cam.cy]]))
    assert ang[0] == pytest.approx(1.0 / cam.fx, rel=1e-3)


def test_points_behind_a_camera_and_pixels_without_rays_are_infinite():
    c1, c2, p1, p2 = pair("pinhole", "pinhole")
    res = ray_residuals(c1, c2, p1, p2, MOTION_R, -MOTION_T)   # mirrored motion: behind
    assert np.mean(np.isinf(res)) > 0.5
    fish = make_camera("fisheye", seed=1)
    res = ray_residuals(fish, c2, np.array([[-500.0, -500.0]]), p2[:1], MOTION_R, MOTION_T)
    assert np.isinf(res[0])


@pytest.mark.parametrize("types", [("pinhole", "pinhole"), ("pinhole", "fisheye"), ("stereo", "pinhole")])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_filter_keeps_the_true_matches_and_rejects_the_outliers(types, seed):
    c1, c2, p1, p2 = pair(*types, n=200, seed=seed)
    rng = np.random.default_rng(7 + seed)
    bad = rng.choice(len(p2), 50, replace=False)
    p2 = p2.copy()
    w, h = c2.image_size
    p2[bad] = rng.uniform([0, 0], [w - 1, h - 1], size=(50, 2))
    p1 = p1 + rng.normal(scale=0.3, size=p1.shape)           # pixel noise, graceful
    m, motion = filter_matches(c1, c2, p1, p2, views=(3, 5), seed=seed)
    truth = np.ones(len(p1), bool)
    truth[bad] = False
    assert m.views == (3, 5) and len(m) == len(p1)
    assert np.mean(m.status[truth] == AUTO) > 0.95
    assert np.mean(m.status[~truth] == OUTLIER) > 0.85      # a random pixel may fall near its curve
    ang = np.degrees(np.linalg.norm(cv2.Rodrigues(motion.R @ MOTION_R.T)[0]))
    assert ang < 0.5
    cos = motion.t @ MOTION_T / np.linalg.norm(motion.t) / np.linalg.norm(MOTION_T)
    assert cos > 0.99
    if motion.scale_known:                                   # a non-central camera: metric
        assert np.linalg.norm(motion.t) == pytest.approx(np.linalg.norm(MOTION_T), rel=0.05)


def test_tracks_join_the_matches_of_three_views_and_drop_conflicts():
    a, b, c = np.array([[1.0, 1.0], [5, 5]]), np.array([[2.0, 2], [6, 6]]), np.array([[3.0, 3], [7, 7]])
    m01 = PairMatches.from_pixels((0, 1), a, b)
    m12 = PairMatches.from_pixels((1, 2), b[:1], c[:1])
    out = PairMatches.from_pixels((0, 2), [[9.0, 9]], [[9.0, 9]], status=[OUTLIER])
    view, point, pixel = tracks_from_pairs([m01, m12, out])
    assert sorted(zip(point.tolist(), view.tolist())) == [(0, 0), (0, 1), (0, 2), (1, 0), (1, 1)]
    assert np.array_equal(pixel[(point == 0) & (view == 2)], [[3.0, 3.0]])
    # a track that reaches view 0 at two different pixels is ambiguous: dropped
    clash = PairMatches.from_pixels((2, 0), [[3.0, 3]], [[5.0, 5]], status=[MANUAL])
    view, point, _ = tracks_from_pairs([m01, m12, clash])
    assert len(view) == 0


# --- two central cameras under noise: the baseline's sign after refinement ---------------
SEEDS = range(6)


def _noisy_pair(seed, n=200, sigma=0.3):
    """(cam1, cam2, px1 with σ px of noise, px2) of the pinhole–pinhole pair."""
    c1, c2, p1, p2 = pair("pinhole", "pinhole", n=n, seed=seed)
    return c1, c2, p1 + np.random.default_rng(seed + 10).normal(scale=sigma, size=p1.shape), p2


@pytest.mark.parametrize("threshold", [None, 0.01])
def test_noisy_central_pair_keeps_the_baseline_in_front(threshold):
    u = MOTION_T / np.linalg.norm(MOTION_T)
    for seed in SEEDS:
        c1, c2, p1, p2 = _noisy_pair(seed)
        o1, d1 = c1.unproject(p1)
        o2, d2 = c2.unproject(p2)
        m = relative_motion(o1, d1, o2, d2, threshold=threshold, seed=seed)
        assert m.method == "essential"
        assert m.t @ u > 0.99, (seed, m.t)
        d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
        d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
        front = np.isfinite(angular_residuals(m.R, m.t, o1, d1, o2, d2)).mean()
        assert front > 0.95, (seed, front)


def test_noisy_central_pair_reconstructs_its_points():
    for seed in SEEDS:
        c1, c2, p1, p2 = _noisy_pair(seed, n=120)
        n = len(p1)
        tracks = Tracks(np.repeat([0, 1], n), np.tile(np.arange(n), 2), np.vstack([p1, p2]))
        rec = reconstruct([c1, c2], tracks, ba="ray-point")
        assert np.isfinite(rec.points).all(1).mean() > 0.9, seed
        t = rec.t[1] / np.linalg.norm(rec.t[1])
        assert t @ MOTION_T / np.linalg.norm(MOTION_T) > 0.99, seed
        assert np.degrees(np.arccos(np.clip((np.trace(rec.R[1].T @ MOTION_R) - 1) / 2, -1, 1))) < 1


def test_noisy_central_pair_filter_keeps_the_true_baseline():
    for seed in SEEDS:
        c1, c2, p1, p2 = _noisy_pair(seed)
        m, motion = filter_matches(c1, c2, p1, p2, seed=seed)
        assert motion.t @ MOTION_T / np.linalg.norm(MOTION_T) > 0.99, seed
        assert np.mean(m.status == AUTO) > 0.9, seed
