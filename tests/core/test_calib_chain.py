"""Complete generic calibration by pose chaining (docs/algorithms.md §5.1–§5.3, §5.6) on the
simulator.

Guards: exact recovery of rays and poses from noise-free per-pixel matches for every
simulator camera type with its true kind; the added error of sparse chessboard corners
+ interpolation; the reprojection RMS against its statistical expectation under noise;
ray errors shrinking as grids are added; the recorded chain (steps, reference, overlap,
exclusion); the slightly-non-central pipeline; the result type's round trip.
"""
from __future__ import annotations

import numpy as np
import pytest

from core.calib.bundle import covariance, residuals
from core.calib.chain import (CalibrationError, bundle_problem, calibrate_generic,
                              fit_axis)
from core.calib.result import Calibration
from core.jobs import Cancelled
from core.sim.scenes import dense_scene, errors, sparse_scene, to_model_frame

# every simulator camera type whose true kind the generic chain calibrates exactly
EXACT_TYPES = ["pinhole", "fisheye", "parabolic", "hyperbolic", "spherical", "spherical-axial",
               "hyperbolic-offaxis", "stereo", "rig"]


@pytest.mark.parametrize("ctype", EXACT_TYPES)
def test_exact_recovery_per_pixel_matches(ctype):
    step = 8 if ctype not in ("pinhole", "stereo", "rig") else 20
    ms, truth = dense_scene(ctype, K=6, seed=0, min_views=2, step=step)
    kind = truth["camera"].kind
    cal = calibrate_generic(ms, kind, robust=False)
    assert cal.kind == kind
    assert cal.info["pipeline"] == f"linear {kind}"
    e = errors(cal, ms, truth)
    assert len(e["angle"]) > 100
    assert e["angle"].max() < 1e-6                      # degrees
    assert e["line"].max() < 1e-6 * 10.0               # target units (grid side 10)
    assert e["rot"].max() < 1e-6 and e["trel"].max() < 1e-6
    assert cal.rms_px() < 1e-6 and cal.ray_point_rms() < 1e-9
    assert len(cal.image_ids) >= 5


@pytest.mark.parametrize("ctype", ["pinhole", "rig"])
def test_exact_recovery_with_robust_defaults(ctype):
    """The robust steps (suspect filter, RANSAC poses, robust loss, outlier rounds) leave
    exact data exact and flag nothing."""
    ms, truth = dense_scene(ctype, K=6, seed=0, min_views=2)
    cal = calibrate_generic(ms, truth["camera"].kind)
    e = errors(cal, ms, truth)
    assert e["angle"].max() < 1e-6 and e["rot"].max() < 1e-6
    assert cal.n_outliers() == 0


@pytest.mark.parametrize("kind", ["axial", "noncentral"])
def test_pushbroom_from_its_plane_based_start(kind):
    """A linear pushbroom meets two lines (its track and a line at infinity): no linear
    start of the thesis exists (the axial system has nullity 2, tested in
    test_calib_linear_sim), so the chain starts from the plane-based pushbroom and
    recovers rays and poses exactly; the central model is refused with the reason."""
    ms, truth = dense_scene("pushbroom", K=6, seed=0, min_views=2)
    cal = calibrate_generic(ms, kind, robust=False)
    assert cal.info["pipeline"] == f"linear pushbroom start → {kind} bundle adjustment"
    assert "linear pushbroom on 6 grids (track along u" in cal.info["init_method"]
    e = errors(cal, ms, truth)
    assert len(e["angle"]) > 300
    assert e["angle"].max() < 1e-6 and e["line"].max() < 1e-5
    assert e["rot"].max() < 1e-6 and e["trel"].max() < 1e-6
    if kind == "axial":
        d = truth["camera"].axis_dir @ to_model_frame(cal, ms.ids(), truth["R"], truth["t"])[0]
        assert abs(abs(cal.model.axis_dir @ d) - 1) < 1e-12


def test_chain_steps_reference_and_exclusion():
    ms, truth = dense_scene("pinhole", K=8, seed=1, min_views=1)
    seen = []
    cal = calibrate_generic(ms, "central", robust=False,
                            progress=lambda d, t, m: seen.append((d, t, m)))
    ids = ms.ids()
    ov = cal.info["overlap"]
    assert ov.shape == (8, 8) and np.array_equal(ov, ov.T)
    assert cal.info["overlap_ids"] == ids
    assert cal.info["reference"] == cal.info["suggested_reference"] == cal.image_ids[0]
    np.testing.assert_allclose(cal.R[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(cal.t[0], 0, atol=1e-12)
    steps = cal.steps
    assert steps[0].action == "init" and steps[0].index == 0
    assert [s.index for s in steps] == list(range(len(steps)))
    adds = [s for s in steps if s.action == "add"]
    assert len(steps[0].grids_in) + len(adds) == 8
    for s in adds:
        assert s.grids_in[-1] == s.image_ids[0]
        assert set(s.rms_per_grid) == set(s.grids_in)
        assert max(s.rms_per_grid.values()) < 1e-9
    assert steps[-1].reproj_rms_px is not None
    assert seen and seen[-1][0] == seen[-1][1]
    # removing a grid and re-running, and another reference
    drop = cal.image_ids[3]
    cal2 = calibrate_generic(ms, "central", robust=False, exclude=[drop], reference=ids[2])
    assert drop not in cal2.image_ids and len(cal2.image_ids) == 7
    assert cal2.steps[0].action == "remove" and cal2.steps[0].image_ids == (drop,)
    assert cal2.steps[1].action == "init"
    assert cal2.image_ids[0] == ids[2] and cal2.info["reference"] == ids[2]
    assert drop not in cal2.residuals_px
    e = errors(cal2, ms, truth)
    assert e["angle"].max() < 1e-6
    with pytest.raises(CalibrationError, match="unknown"):
        calibrate_generic(ms, "central", exclude=["nope"])
    with pytest.raises(CalibrationError, match="reference"):
        calibrate_generic(ms, "central", reference="nope")


def test_cancel_stops_the_chain():
    ms, _ = dense_scene("pinhole", K=6, seed=2)
    calls = {"n": 0}

    def cancel():
        calls["n"] += 1
        return calls["n"] > 3

    with pytest.raises(Cancelled):
        calibrate_generic(ms, "central", cancel=cancel)


@pytest.mark.parametrize("ctype,max_median_deg", [("pinhole", 0.02), ("fisheye", 0.3)])
def test_sparse_corners_interpolation_error(ctype, max_median_deg):
    """Noise-free chessboard corners: rays at other grids' corners come from local
    homography interpolation (docs/algorithms.md §6); the error this adds is measured here."""
    ms, truth = sparse_scene(ctype, K=8, seed=0)
    cal = calibrate_generic(ms, "central", robust=False)
    assert cal.info["pixel_mode"] == "interpolate"
    e = errors(cal, ms, truth)
    med, p95 = np.median(e["angle"]), np.percentile(e["angle"], 95)
    print(f"\n{ctype} sparse corners: ray angle error median {med:.2e}°, p95 {p95:.2e}°, "
          f"reprojection RMS {cal.rms_px():.3f} px, pose rot {e['rot'].max():.1e}")
    assert 0 < med < max_median_deg
    assert e["rot"].max() < 0.01
    assert cal.rms_px() < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("ctype", ["pinhole", "stereo", "rig"])
def test_noise_rms_matches_statistical_expectation(ctype):
    """σ = 0.5 px per coordinate, 12 grids, true kind: the per-coordinate reprojection
    RMS is within 10% of σ·√(1 − p/n) (p: 2|3|4 per ray + shared + 6 per grid, n: 2 per
    observation)."""
    sigma = 0.5
    ms, truth = dense_scene(ctype, K=12, seed=3, noise_px=sigma, min_views=3)
    cal = calibrate_generic(ms, truth["camera"].kind, robust=False)
    p, n = cal.info["n_params"], cal.info["n_residuals"]
    expected = sigma * np.sqrt(1 - p / n)
    per_coord = cal.rms_px() / np.sqrt(2)
    print(f"\n{ctype}: per-coordinate RMS {per_coord:.4f} px, expected {expected:.4f} "
          f"(p={p}, n={n})")
    assert abs(per_coord / expected - 1) < 0.10
    # the rebuilt BA problem: linearised pixel residuals agree with the projection search
    # (to 1% central / axial; the interpolated non-central field differs by ~6%),
    # and its covariance's noise estimate is the true σ
    prob, st, _ = bundle_problem(cal, ms)
    r = residuals(prob, st)
    assert abs(np.sqrt(np.mean(r ** 2)) / per_coord - 1) < 0.10
    cov = covariance(prob, st)
    assert abs(cov.sigma / sigma - 1) < 0.10
    assert np.all(np.isfinite(cov.direction_std_rad()))


@pytest.mark.slow
def test_ray_errors_shrink_as_grids_are_added():
    ms, truth = dense_scene("pinhole", K=16, seed=4, noise_px=0.5, min_views=1)
    ids = ms.ids()
    runs = []
    for k in (4, 8, 16):
        cal = calibrate_generic(ms, "central", robust=False, exclude=ids[k:])
        e = errors(cal, ms, truth, align=True)
        runs.append({tuple(p): a for p, a in zip(e["pixels"], e["angle"])})
    common = set(runs[0]) & set(runs[1]) & set(runs[2])     # the rays of the first run
    assert len(common) > 200
    med = [float(np.median([r[p] for p in common])) for r in runs]
    print(f"\nmedian ray angle error of the same {len(common)} rays for 4, 8, 16 grids: {med}")
    assert med[0] > med[1] > med[2]
    assert med[2] < 0.7 * med[0]


def test_slightly_noncentral_request_uses_central_pipeline():
    """Central data asked for as non-central: the linear system is ill-conditioned, so the
    §5.6 pipeline runs (central init and chaining, then non-central BA)."""
    ms, truth = dense_scene("fisheye", K=6, seed=0, min_views=3, step=8, noise_px=0.2)
    cal = calibrate_generic(ms, "noncentral", robust=False)
    assert cal.kind == "noncentral"
    assert "§5.6" in cal.info["pipeline"]
    assert any("ill-conditioned" in w or "failed" in w for w in cal.warnings)
    e = errors(cal, ms, truth)
    assert np.median(e["angle"]) < 0.5
    assert cal.rms_px() < 0.5


def test_spherical_mirror_calibrated_as_noncentral_is_exact():
    """The spherical catadioptric camera (axial, nearly central) asked for as non-central:
    the non-central linear system is ambiguous, the §5.6 pipeline recovers it exactly."""
    ms, truth = dense_scene("spherical", K=6, seed=0, min_views=2, step=8)
    cal = calibrate_generic(ms, "noncentral", robust=False)
    assert cal.kind == "noncentral" and "§5.6" in cal.info["pipeline"]
    e = errors(cal, ms, truth)
    assert e["angle"].max() < 1e-6 and e["line"].max() < 1e-5 and e["rot"].max() < 1e-6


def test_fit_axis_recovers_a_line_met_by_rays():
    rng = np.random.default_rng(0)
    a, u = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.9, -0.2])
    u /= np.linalg.norm(u)
    o = a + rng.uniform(-3, 3, 50)[:, None] * u
    d = rng.normal(size=(50, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = o + rng.uniform(-2, 2, 50)[:, None] * d          # origins slid along the rays
    p, ad = fit_axis(o, d)
    assert abs(abs(ad @ u) - 1) < 1e-9
    w = p - a
    assert np.linalg.norm(w - (w @ u) * u) < 1e-8


def test_calibration_result_round_trip():
    ms, _ = dense_scene("stereo", K=5, seed=5, min_views=2, step=32)
    cal = calibrate_generic(ms, "axial", robust=False)
    d = cal.to_dict()
    back = Calibration.from_dict(d)
    assert back.image_ids == cal.image_ids and back.frame == "grid:0"
    np.testing.assert_array_equal(back.R, cal.R)
    np.testing.assert_array_equal(back.model.directions, cal.model.directions)
    np.testing.assert_array_equal(back.model.axis_dir, cal.model.axis_dir)
    assert back.steps == cal.steps
    assert back.rms_px() == cal.rms_px() and back.p95_px() == cal.p95_px()
    assert back.ray_point_rms() == cal.ray_point_rms()
    s = cal.summary()
    assert s["kind"] == "axial" and s["n_images"] == len(cal.image_ids) >= 4 \
        and s["median_px"] <= s["p95_px"] \
        <= s["max_px"]
    assert any("mirror" in w for w in cal.warnings)


@pytest.mark.slow
def test_poor_axial_linear_start_is_rerun_from_the_central_start():
    """Stereo, σ 0.3 px, 16 grids, seed 1: the axial linear start fits its three grids
    (after its polish) but leads the chain into a wrong basin (17 % of the observations
    flagged); the central initialisation with axial chaining is run too and the better
    calibration kept."""
    ms, _ = dense_scene("stereo", K=16, seed=1, noise_px=0.3)
    cal = calibrate_generic(ms, "axial")
    assert cal.kind == "axial"
    assert any("kept the central-init start" in w for w in cal.warnings)
    assert cal.info["pipeline"].startswith("central init")
    # reprojection RMS at its statistical expectation σ√2·√(1 − p/n) (within 10 %)
    n = 2 * cal.n_observations()
    expected = 0.3 * np.sqrt(2) * np.sqrt(1 - cal.info["n_params"] / n)
    assert 0.9 * expected < cal.rms_px() < 1.1 * expected
    assert cal.n_outliers() < 0.02 * cal.n_observations()


@pytest.mark.slow
@pytest.mark.parametrize("seed", [4, 20])
def test_stereo_chained_on_axial_rays_after_a_central_init(seed):
    """Sparse stereo data (every 30 px, 12 grids, σ 0.3 px): the axial linear start fails
    (metric upgrade) and the §5.6 chaining on one centre ends in a wrong basin (seed 4:
    RMS 0.41 px; seed 20: 9 % flagged, 1.1° median ray error); chaining against axial
    rays after the central initialisation reaches the noise (the truth-started fit)."""
    ms, truth = dense_scene("stereo", K=12, seed=seed, noise_px=0.3, step=30)
    cal = calibrate_generic(ms, "axial")
    assert cal.info["pipeline"] == "central init → axial chaining → axial bundle adjustment"
    n = 2 * cal.n_observations()
    expected = 0.3 * np.sqrt(2) * np.sqrt(1 - cal.info["n_params"] / n)
    assert 0.9 * expected < cal.rms_px() < 1.1 * expected
    assert cal.n_outliers() < 0.01 * cal.n_observations()
    assert np.median(errors(cal, ms, truth, align=True)["angle"]) < 0.25


@pytest.mark.slow
@pytest.mark.parametrize("ctype,kind,K", [("pinhole", "central", 10), ("rig", "noncentral", 16)])
def test_warm_start_from_a_calibration_on_more_grids(ctype, kind, K):
    """A cross-validation fold: starting from the full calibration's poses gives the
    calibration of the subset that a cold start gives (pixels seen by ≥ 3 grids, so
    that the non-central rays of the subset are still overdetermined)."""
    ms, _ = dense_scene(ctype, K=K, seed=2, noise_px=0.3, min_views=3)
    full = calibrate_generic(ms, kind, robust=False)
    out = {full.image_ids[0], full.image_ids[5]}       # the full fit's reference among them
    warm = calibrate_generic(ms, kind, exclude=out, init=full, robust=False)
    cold = calibrate_generic(ms, kind, exclude=out, robust=False)
    assert warm.info["pipeline"] == f"warm start → {kind} bundle adjustment"
    assert set(warm.image_ids) == set(cold.image_ids) == set(ms.ids()) - out
    assert warm.rms_px() == pytest.approx(cold.rms_px(), rel=0.002)
    with pytest.raises(CalibrationError, match="no flips or mirror"):
        calibrate_generic(ms, kind, exclude=out, init=full, mirror=True)


def test_a_grid_the_outlier_rounds_leave_with_too_few_points_is_left_out_with_a_warning():
    """Issue 13: the outlier rounds of the final bundle can leave a grid with fewer than 3
    observations on calibrated rays; the bundle cannot pose it, so it is unposed with a
    warning naming it (the calibration once ended: "a grid has fewer than 3 observations
    on calibrated rays")."""
    from core.calib.chain_state import ChainState
    from core.calib.pixels import PixelTable
    from core.jobs import Reporter

    rng = np.random.default_rng(3)
    P = 30
    Q0 = np.column_stack([rng.uniform(-1, 1, (P, 2)), np.ones(P)])
    Q = np.stack([Q0, 2.0 * Q0, 3.0 * Q0])        # three grids on the same central rays
    px = Q0[:, :2] * 100.0 + 320.0
    table = PixelTable(px, Q, np.zeros((3, P), bool), np.array(["a", "b", "c"]))
    ch = ChainState(table, "central", planar=True, robust=True, rep=Reporter(None))
    ch.posed = [0, 1, 2]
    ch.R[:] = np.eye(3)
    ch.t[:] = 0.0
    ch.center = np.zeros(3)
    ch.refit_rays()
    ch.leave_out_thin_grids()
    assert ch.posed == [0, 1, 2] and not ch.warnings       # nothing thin: nothing changes
    ch.drop[2, 2:] = True                                  # grid c keeps 2 observations
    ch.leave_out_thin_grids()
    assert ch.posed == [0, 1]
    assert np.isnan(ch.R[2]).all() and np.isnan(ch.t[2]).all()
    assert len(ch.warnings) == 1 and "grid c left out: only 2 of its points" in ch.warnings[0]
    ch.bundle()                                            # the bundle runs on the rest
