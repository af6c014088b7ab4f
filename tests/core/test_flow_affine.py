"""Affine self-calibration from translations only (docs/algorithms.md §8): the
constructive algorithm is exact up to a 3×3 transform on noise-free flow curves, from
exactly 4 translations once the cycles of step 3 are closed."""
import numpy as np
import pytest

from core.geometry import unit
from core.selfcal import SelfCalibrationError, self_calibrate_flow
from core.selfcal.flow_affine import MIN_CROSSING_SINE, _unambiguous, cycle_point, solve_affine
from core.sim import make_camera
from core.sim.flow_truth import affine_flows, ray_errors

TS = unit(np.array([[0.1, 0.05, 1], [0.5, 0.1, 1], [-0.2, 0.4, 1], [0.05, -0.35, 1]]))
BASIS = unit(np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]]))


def _with_diagonal(ts):
    """A fifth translation towards the diagonal point (t1 × t2) × (t3 × t4)."""
    y = unit(np.cross(np.cross(ts[0], ts[1]), np.cross(ts[2], ts[3])))
    return np.vstack([ts, y if y[2] > 0 else -y])


@pytest.mark.parametrize("typ", ["pinhole", "fisheye", "parabolic", "hyperbolic"])
def test_four_translations_suffice_and_are_exact(typ):
    """The thesis's claim: 4 translations, no 3 collinear, FOEs in the image."""
    cam = make_camera(typ, seed=1)
    res = self_calibrate_flow(affine_flows(cam, TS, seed=0), cam.image_size)
    assert res.ambiguity == "affine" and res.model is None
    assert len(res.pixels) > 150                       # far beyond the 7 of the quadrangle
    err = ray_errors(cam, res.pixels, res.directions, "affine")
    assert err.max() < 1e-6
    # a 3×3 transform is needed: the best rotation alone does not fit
    assert np.median(ray_errors(cam, res.pixels, res.directions, "rotation")) > 1e-2


def test_the_cycles_start_the_growth():
    """Without the flow curves of the cycles, step 2 closes on the quadrangle: the line of
    an FOE and a diagonal point is always one of its 6 sides (4 FOEs + 3 diagonal points)."""
    cam = make_camera("fisheye", seed=1)
    with pytest.raises(SelfCalibrationError, match="closes after 7 directions"):
        solve_affine(affine_flows(cam, TS, passes=2, seed=0, cycles=False))
    res = solve_affine(affine_flows(cam, TS, seed=0))
    assert res.residuals["cycle_points"] == 12         # 2 on each of the 6 sides


def test_cycle_point_closes_the_triangle():
    """On F1F2 of the basis quadrangle: the pixel followed along translation 3 to F1F4,
    translation 2 to F1F3 and translation 4 comes back to itself only at (1, 2, 0)."""
    f1, f2, f3, f4 = BASIS
    lines = unit(np.cross(f1, np.array([f2, f4, f3])))
    p = cycle_point(f1, lines, np.array([f3, f2, f4]))
    assert abs(abs(p @ unit(np.array([1.0, 2, 0]))) - 1) < 1e-12
    q = np.cross(np.cross(f3, p), lines[1])
    r = np.cross(np.cross(f2, q), lines[2])
    assert abs(unit(np.cross(f4, r)) @ p) < 1e-12          # R P passes through F4
    other = unit(np.array([1.0, 3, 0]))                     # any other point does not close
    q = np.cross(np.cross(f3, other), lines[1])
    assert abs(unit(np.cross(f4, np.cross(np.cross(f2, q), lines[2]))) @ other) > 0.01


def test_three_pencils_do_not_fix_the_rays():
    """The counting argument: (x, y, z) ↦ (x², y², z²) keeps every line through e₁, e₂, e₃
    (3 translations' pencils) but bends the lines through (1, 1, 1): the 4th pencil is what
    forces a projective map."""
    rng = np.random.default_rng(0)
    for centre in np.eye(3):
        other = unit(rng.normal(size=3))
        pts = unit(centre + rng.uniform(-2, 2, (6, 1)) * other)
        sq = unit(pts ** 2 * np.sign(pts))
        assert np.linalg.svd(np.vstack([sq, centre]))[1][-1] < 1e-12      # still one plane
    pts = unit(BASIS[3] + np.linspace(-0.5, 0.5, 6)[:, None] * unit(np.array([1.0, -0.5, 0.2])))
    assert np.linalg.svd(pts ** 2)[1][-1] > 1e-3                           # no longer a line


@pytest.mark.parametrize("typ", ["fisheye", "parabolic"])
def test_a_fifth_translation_keeps_it_exact(typ):
    cam = make_camera(typ, seed=2)
    flows = affine_flows(cam, _with_diagonal(TS), passes=2, seed=0)
    res = solve_affine(flows)
    err = ray_errors(cam, res.pixels, res.directions, "affine")
    assert len(res.pixels) > 200 and err.max() < 1e-6


@pytest.mark.parametrize("typ", ["pinhole", "fisheye"])
def test_matching_noise_degrades_gracefully(typ):
    """σ = 0.3 px on every curve pixel and FOE, 4 camera/noise seeds, 4 translations:
    every seed gives hundreds of rays (the tolerances follow the estimated noise, no
    refusal), each seed's median error stays below 0.2° and the median of the seeds'
    RMS below 0.5° (measured ~0.03° and ~0.1°; benchmarks/selfcal_flow_affine.py)."""
    medians, rms = [], []
    for seed in range(4):
        cam = make_camera(typ, (640, 480), seed)
        res = solve_affine(affine_flows(cam, TS, passes=2, noise_px=0.3, seed=seed))
        err = ray_errors(cam, res.pixels, res.directions, "affine")
        err = err[np.isfinite(err)]
        assert len(err) > 300
        assert abs(res.residuals["pixel_noise"] - 0.3) < 0.05          # the noise it adapted to
        medians.append(np.median(err))
        rms.append(np.sqrt(np.mean(err ** 2)))
    assert max(medians) < np.radians(0.2)
    assert np.median(rms) < np.radians(0.5)


@pytest.mark.parametrize("typ", ["fisheye", "parabolic"])
def test_one_pixel_noise_has_no_wild_rays(typ):
    """σ = 1 px, 4 translations, 4 camera/noise seeds: no ray is more than 10° off and no
    seed's RMS exceeds 2.5° (measured ≤ 7° and ≤ 1.3° over 8 seeds; before the ambiguity
    rule, the converged refit and the crossing-angle cut: up to 90° and 42° RMS on
    fisheye seed 2). Every ray kept is where its curves cross at a sine ≥ 1/2."""
    for seed in range(4):
        cam = make_camera(typ, (640, 480), seed)
        res = solve_affine(affine_flows(cam, TS, passes=2, noise_px=1.0, seed=seed))
        err = np.degrees(ray_errors(cam, res.pixels, res.directions, "affine"))
        err = err[np.isfinite(err)]
        assert len(err) > 150
        assert err.max() < 10 and np.sqrt(np.mean(err ** 2)) < 2.5, (seed, err.max())
        assert any("cross at less than 30°" in w for w in res.warnings)


def test_a_point_on_two_curves_of_one_translation_fixes_neither():
    """Through a pixel passes one flow curve of each translation: a point within the noise
    of curves 0 and 1 (both of translation 0) is where they are not told apart (their
    FOE), so it keeps only its curves 2 (translation 1) and 3 (translation 2)."""
    owner = np.array([0, 0, 1, 2])
    assert _unambiguous({0, 1, 2, 3}, owner) == {2, 3}
    assert _unambiguous({0, 2}, owner) == {0, 2}
    assert 0 < MIN_CROSSING_SINE < 1


def test_fewer_than_four_translations_are_refused():
    cam = make_camera("fisheye", seed=1)
    flows = affine_flows(cam, TS, seed=0)[:3]
    with pytest.raises(SelfCalibrationError, match="needs 4 translations"):
        solve_affine(flows)
