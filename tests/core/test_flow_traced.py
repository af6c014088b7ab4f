"""The affine self-calibration from exactly 4 translations traced in rendered images
(core.selfcal.flow_traced; docs/algorithms.md §8): the sides, the cycles and the
crossings are traced through the DIS flows of core.sim.textured renders, and the rays
come out up to a 3×3 transform."""
import numpy as np
import pytest

from core.geometry import unit
from core.selfcal import SelfCalibrationError
from core.selfcal.flow_curves import FlowCurve
from core.selfcal.flow_traced import _beyond, calibrate_translations, whole_side
from core.sim import make_camera
from core.sim.flow_truth import ray_errors
from core.sim.textured import Motion, TexturedScene, render_sequence

#: 4 directions whose FOEs' quadrangle has a cycle triangle ≥ 35 px from every FOE and
#: border of a 320×240 fisheye (benchmarks/selfcal_flow_traced.py)
FISHEYE_TS = unit(np.array([[0.908, 0.265, 0.324], [0.501, -0.076, 0.862], [-0.672, 0.196, 0.714],
                            [0.55, -0.764, 0.338]]))


@pytest.mark.parametrize("seed", [0, 1])
def test_four_rendered_translations_calibrate(seed):
    """A 320×240 fisheye (200°), 4 translations of 5 frames in a textured room, per camera
    and scene seed: the cycles close, and the rays are within a few degrees of the truth
    after the best 3×3 transform (measured, seeds 0 and 1: 152 and 116 rays, median 2.9°
    and 2.4°, RMS 4.4° and 3.2°; the refined FOEs' pixel errors, up to 0.8 px, and the
    traced curves' ~0.2 px drift bound it)."""
    cam = make_camera("fisheye", (320, 240), seed)
    scene = TexturedScene(seed=seed + 1)
    seqs = [render_sequence(cam, scene, Motion.translation(t, 0.08), 5).images for t in FISHEYE_TS]
    res = calibrate_translations(seqs)
    err = np.degrees(ray_errors(cam, res.pixels, res.directions, "affine"))
    err = err[np.isfinite(err)]
    assert res.residuals["cycles"] >= 1 and 0.05 < res.residuals["tracing_px"] < 1.0
    assert len(err) > 60
    assert np.median(err) < 4.0 and np.sqrt(np.mean(err ** 2)) < 8.0, (np.median(err), np.sqrt(np.mean(err ** 2)))
    # a 3×3 transform is needed: the best rotation alone does not fit
    assert np.median(ray_errors(cam, res.pixels, res.directions, "rotation")) > np.radians(5)


def test_a_side_is_joined_through_its_foe_and_a_chain_continued_beyond_it():
    """whole_side: translation j's tracing beyond F_i, then translation i's; _beyond: a
    chain running into the FOE along a parabola continues on the same parabola."""
    fi = np.array([50.0, 50.0])
    ci = FlowCurve(fi + np.column_stack([np.arange(3, 40.0), np.zeros(37)]), "ti", hops=False)
    cj = FlowCurve(fi + np.column_stack([np.arange(40, -40.0, -1), np.zeros(80)]), "tj", hops=False)
    side = whole_side(ci, cj, fi)
    assert side.pixels[0, 0] < fi[0] - 30 and side.pixels[-1, 0] > fi[0] + 30
    assert whole_side(ci, None, fi) is ci
    u = np.arange(40.0, 2.0, -1.0)
    chain = fi + np.column_stack([u, 0.01 * u ** 2])
    x = _beyond(chain, fi)
    r = u[-1]
    assert np.linalg.norm(x - (fi + [-2 * r, 0.01 * (2 * r) ** 2])) < 0.1        # px
    assert np.isnan(_beyond(chain[::-1], fi)).all()                  # running away from the FOE


def test_it_takes_exactly_four_translations():
    with pytest.raises(SelfCalibrationError, match="exactly 4 translations"):
        calibrate_translations([[np.zeros((8, 8), np.uint8)] * 2] * 3)
