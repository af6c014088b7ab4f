"""core.sfm.motion: the generalised essential matrix, its nullity table and fallbacks,
RANSAC, on simulated camera mixtures with ground truth (spec §7.1)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.sfm import SfmError, generalized_system, relative_motion
from core.sim import camera_geometry
from core.sim.sfm_scenes import sfm_scene

# the spec's nullity table (§7.1): camera pair → (scene, nullity, fallback method)
TABLE = [
    (("noncentral", "noncentral"), "any", 1, "17"),
    (("rig", "rig"), "within", 2, "central-approx"),
    (("axial", "axial"), "any", 2, "central-approx"),
    (("stereo", "stereo"), "within", 4, "central-approx"),
    (("pinhole", "fisheye"), "any", 10, "essential"),
    (("noncentral", "pinhole"), "any", 1, "17"),
    (("rig", "pinhole"), "any", 1, "17"),
    (("stereo", "fisheye"), "any", 4, "central-approx"),
    (("axial", "pinhole"), "any", 4, "central-approx"),
]


def _pair(cameras, rig_matches="any", noise_px=0.0, seed=0, n_points=60):
    sc = sfm_scene(cameras, rig_matches=rig_matches, noise_px=noise_px, seed=seed,
                   n_points=n_points)
    o1, d1 = sc.rays(0)
    o2, d2 = sc.rays(1)
    return sc, o1, d1, o2, d2


def _errors(sc, m):
    """(rotation error deg, translation error: relative if metric, else angle deg between
    the baselines of the optical centres)."""
    eR = np.degrees(Rotation.from_matrix(m.R @ sc.R[1].T).magnitude())
    if m.scale_known:
        return eR, np.linalg.norm(m.t - sc.t[1]) / np.linalg.norm(sc.t[1])
    c1, c2 = (camera_geometry(mo)["center"] for mo in sc.models[:2])   # unit baseline
    b_true, b = sc.R[1] @ c2 + sc.t[1] - c1, m.R @ c2 + m.t - c1
    cos = b @ b_true / np.linalg.norm(b) / np.linalg.norm(b_true)
    return eR, np.degrees(np.arccos(np.clip(cos, -1, 1)))


@pytest.mark.parametrize("cameras, rig_matches, expected, method", TABLE)
def test_nullity_table_is_reproduced_and_each_fallback_recovers_the_motion(
        cameras, rig_matches, expected, method):
    sc, o1, d1, o2, d2 = _pair(cameras, rig_matches)
    both = np.isfinite(o1).all(1) & np.isfinite(o2).all(1)
    assert both.sum() >= 40
    o1, d1, o2, d2 = (a[both] for a in (o1, d1, o2, d2))
    # the 17-point system from the scene's rays, with each camera re-centred on its rays'
    # nearest point (a rigid change of frame): singular values below 1e-8 of the largest
    c = [np.linalg.lstsq(np.sum(np.eye(3) - d[:, :, None] * d[:, None, :], 0),
                         np.sum(o - (o * d).sum(1, keepdims=True) * d, 0), rcond=None)[0]
         for o, d in ((o1, d1), (o2, d2))]
    s = np.linalg.svd(generalized_system(o1 - c[0], d1, o2 - c[1], d2), compute_uv=False)
    assert np.sum(s <= 1e-8 * s[0]) == expected
    m = relative_motion(o1, d1, o2, d2)
    assert m.nullity == expected and m.method == method
    assert m.scale_known == (expected != 10)
    eR, et = _errors(sc, m)
    assert eR < 1e-7 and et < 1e-7
    assert m.inliers.all()


@pytest.mark.parametrize("cameras", [("pinhole", "fisheye"), ("parabolic", "pinhole"),
                                     ("stereo", "fisheye"), ("rig", "noncentral")])
def test_mixtures_recover_the_motion_exactly_without_ransac(cameras):
    sc, *rays = _pair(cameras, seed=4)
    m = relative_motion(*rays, ransac=False)
    eR, et = _errors(sc, m)
    assert eR < 1e-7 and et < 1e-7


def test_the_26_point_variant_averages_the_blocks_and_is_exact():
    sc, *rays = _pair(("rig", "noncentral"), seed=2, n_points=80)
    m = relative_motion(*rays, method="26")
    assert m.method == "26"
    eR, et = _errors(sc, m)
    assert eR < 1e-7 and et < 1e-7


@pytest.mark.parametrize("cameras, max_R, max_t", [(("pinhole", "fisheye"), 5.0, 5.0),
                                                   (("stereo", "fisheye"), 5.0, 0.5),
                                                   (("rig", "rig"), 5.0, 0.5)])
def test_noise_gives_bounded_errors_over_seeds(cameras, max_R, max_t):
    errs = []
    for seed in (0, 1, 2):
        sc, *rays = _pair(cameras, noise_px=0.3, seed=seed, n_points=100)
        m = relative_motion(*rays)
        errs.append(_errors(sc, m))
        assert m.inliers.sum() > 0.8 * sc.seen[:2].all(0).sum()
    errs = np.array(errs)
    assert np.all(errs[:, 0] < max_R) and np.all(errs[:, 1] < max_t)
    assert np.median(errs[:, 0]) > 1e-6                          # the noise is really there


@pytest.mark.parametrize("cameras", [("pinhole", "fisheye"), ("stereo", "fisheye"),
                                     ("rig", "pinhole")])
def test_ransac_rejects_outliers(cameras):
    sc, o1, d1, o2, d2 = _pair(cameras, seed=1, n_points=100)
    rng = np.random.default_rng(7)
    bad = rng.choice(len(o2), len(o2) // 4, replace=False)
    o2, d2 = o2.copy(), d2.copy()
    perm = rng.permutation(bad)
    o2[bad], d2[bad] = o2[perm], d2[perm]                        # wrong matches
    m = relative_motion(o1, d1, o2, d2, seed=3)
    eR, et = _errors(sc, m)
    assert eR < 1e-6 and et < 1e-6
    wrong = np.zeros(len(o1), bool)
    wrong[bad[np.any(o2[bad] != sc.rays(1)[0][bad], axis=1) |
              np.any(d2[bad] != sc.rays(1)[1][bad], axis=1)]] = True
    assert not np.any(m.inliers & wrong)
    assert m.inliers.sum() >= 0.9 * np.sum(~wrong & np.isfinite(o1).all(1) & np.isfinite(o2).all(1))


@pytest.mark.parametrize("cameras", [("rig", "pinhole"), ("rig", "fisheye")])
def test_noise_and_a_fifth_of_outliers_on_a_rig(cameras):
    """Pixel noise and 20 % wrong matches: the 17-point solver is swamped and the central
    approximation errs by the rig's spacing over the depth; its samples are refined, so
    the consensus forms at the first bound (before: 54–72° off for 3 of 12 seeds)."""
    for seed in range(6):
        sc, o1, d1, o2, d2 = _pair(cameras, noise_px=0.3, seed=seed, n_points=150)
        rng = np.random.default_rng(seed + 100)
        good = np.flatnonzero(np.isfinite(o1).all(1) & np.isfinite(o2).all(1))
        bad = rng.choice(good, len(good) // 5, replace=False)
        o2, d2 = o2.copy(), d2.copy()
        perm = rng.permutation(bad)
        o2[bad], d2[bad] = o2[perm], d2[perm]
        m = relative_motion(o1, d1, o2, d2, seed=seed)
        eR, et = _errors(sc, m)
        assert m.scale_known and eR < 2.0 and et < 0.1, (seed, eR, et)
        assert m.inliers[bad].mean() < 0.2


def test_pure_rotation_between_central_cameras_is_refused():
    rng = np.random.default_rng(0)
    d2 = rng.normal(size=(40, 3)) + [0, 0, 4]
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    R = Rotation.from_rotvec([0.1, -0.2, 0.05]).as_matrix()
    with pytest.raises(SfmError, match="pure rotation"):
        relative_motion(np.zeros((40, 3)), d2 @ R.T, np.zeros((40, 3)), d2)


@pytest.mark.parametrize("args, match", [
    ((np.zeros((5, 3)),) * 4, "at least 8"),
    ((np.zeros((10, 3)), np.ones((10, 3)), np.zeros((9, 3)), np.ones((9, 3))), "same N"),
    ((np.zeros((10, 2)),) * 4, r"\(N, 3\)"),
])
def test_bad_input_is_one_clear_error(args, match):
    with pytest.raises(SfmError, match=match):
        relative_motion(*args)


def test_a_minimal_sample_of_17_rays_is_exact_and_a_bad_threshold_is_refused():
    sc, o1, d1, o2, d2 = _pair(("rig", "pinhole"), seed=5)
    ok = np.flatnonzero(np.isfinite(o1).all(1) & np.isfinite(o2).all(1))[:17]
    m = relative_motion(o1[ok], d1[ok], o2[ok], d2[ok], ransac=False)
    assert m.method == "17" and m.nullity == 1
    eR, et = _errors(sc, m)
    assert eR < 1e-7 and et < 1e-7
    with pytest.raises(SfmError, match="threshold"):
        relative_motion(o1, d1, o2, d2, threshold=-1.0)


@pytest.mark.parametrize("cameras", [("noncentral", "pinhole"), ("axial", "pinhole")])
def test_nearly_central_cameras_with_noise_warn_that_the_scale_is_not_determined(cameras):
    # the house covers a small part of the mirrors: their rays nearly meet in one point
    for seed in (0, 1):
        sc, *rays = _pair(cameras, noise_px=0.3, seed=seed, n_points=100)
        m = relative_motion(*rays)
        assert any("scale is poorly determined" in w or "direction of t only" in w
                   for w in m.warnings), m.warnings
        assert np.degrees(Rotation.from_matrix(m.R @ sc.R[1].T).magnitude()) < 5.0
