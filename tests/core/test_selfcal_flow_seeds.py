"""Chains through the other rotation's centre pixel (seeds), robust h, and numerical
failures of the solver turned into one-line refusals: rendered two-rotation scenes
against the simulator's ground truth."""
import math

import numpy as np
import pytest

import core.selfcal.flow_selfcal as flow_selfcal
from core.selfcal import self_calibrate_flow
from core.selfcal.errors import SelfCalibrationError
from core.selfcal.flow import motion_flow, motion_flows
from core.selfcal.flow_metric import _through_p1
from core.sim import make_camera
from core.sim.flow_truth import metric_flows
from core.sim.textured import Motion, TexturedScene, render_sequence

SIZE = (240, 180)


@pytest.fixture(scope="module")
def two_rotations():
    """(rot1 frames, rot2 frames, true centre pixels p₁, p₂) of a pinhole, axes 20° apart."""
    cam = make_camera("pinhole", image_size=SIZE, fov_deg=90.0)
    (r1, r2, _), a1, a2 = metric_flows(cam, math.radians(20.0), seed=0)
    scene = TexturedScene(seed=3)
    seqs = [render_sequence(cam, scene, Motion.rotation(a, r.theta), 4).images for a, r in ((a1, r1), (a2, r2))]
    return seqs[0], seqs[1], r1.centre, r2.centre


def _nearest_px(flow, pixel) -> float:
    """Distance (px) from pixel to the nearest point of any of the flow's hop chains."""
    return min(float(np.min(np.linalg.norm(c.pixels - pixel, axis=1))) for c in flow.curves)


def test_each_rotation_has_a_chain_through_the_other_centre(two_rotations):
    im1, im2, p1, p2 = two_rotations
    rot1, rot2 = motion_flows([(im1, "rotation", "rot1"), (im2, "rotation", "rot2")])
    assert np.linalg.norm(rot1.centre - p1) < 0.5 and np.linalg.norm(rot2.centre - p2) < 0.5
    assert _nearest_px(rot2, rot1.centre) < 1e-9 and _nearest_px(rot1, rot2.centre) < 1e-9
    sp, gap = _through_p1(rot2, np.asarray(rot1.centre))
    assert sp is not None and gap < 0.05
    through = [c for c in rot2.curves if np.min(np.linalg.norm(c.pixels - rot1.centre, axis=1)) < 1e-9]
    assert len(through) == 1 and through[0].hops and len(through[0].pixels) > 20


def test_grid_starts_alone_miss_the_other_centre(two_rotations):
    """Without seeds the grid's chains pass p₁ at an arbitrary distance; with seeds=[p₁] one
    starts there, and the other chains are unchanged in number (± the seed's)."""
    im1, im2, p1, _ = two_rotations
    plain = motion_flow(im2, "rotation", "rot2")
    seeded = motion_flow(im2, "rotation", "rot2", seeds=[p1])
    assert _nearest_px(seeded, p1) < 1e-9 < _nearest_px(plain, p1)
    assert abs(len(seeded.curves) - len(plain.curves)) <= 1


def test_bad_seeds_are_refused_or_ignored(two_rotations):
    im1 = two_rotations[0]
    with pytest.raises(SelfCalibrationError, match="seed"):
        motion_flow(im1[:2], "rotation", "r", seeds=[[np.nan, 3.0]])
    outside = motion_flow(im1[:2], "rotation", "r", seeds=[[-50.0, 10.0]])
    assert all((c.pixels >= -0.5).all() for c in outside.curves)


def test_numerical_failure_is_a_refusal(monkeypatch):
    """A LinAlgError deep in the solver leaves self_calibrate_flow as a SelfCalibrationError."""
    cam = make_camera("pinhole", image_size=(320, 240), fov_deg=90.0)
    flows, _, _ = metric_flows(cam, math.radians(20.0), seed=1)

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("SVD did not converge")
    monkeypatch.setattr(flow_selfcal, "solve_metric", broken)
    with pytest.raises(SelfCalibrationError, match="SVD did not converge"):
        self_calibrate_flow(list(flows), (320, 240))


@pytest.mark.parametrize("kind", ["pinhole", "fisheye"])
def test_translation_curves_are_whole_lines_through_an_inner_foe(kind):
    """With the FOE in the image, curves run through it from one side to the other (so a
    circle about a nearby p₁ is cut twice: a chord), and each lies in one plane through the
    translation direction t (ground truth: its pixels' rays are coplanar with t; checked for
    the pinhole, whose FOE is found to ~0.1 px)."""
    cam = make_camera(kind, (320, 240), seed=1)
    t = np.array([0.25, -0.15, 1.0]) / np.linalg.norm([0.25, -0.15, 1.0])
    seq = render_sequence(cam, TexturedScene(seed=5), Motion.translation(t, 0.12), 3)
    mf = motion_flow(seq.images, "translation", "tr1", step=20.0)
    foe = cam.project(t[None])[0]
    whole = []
    for c in mf.curves:
        r = c.pixels - foe
        far = np.linalg.norm(r, axis=1) > 30
        if far.sum() > 4 and (r[far] @ r[far][0] < 0).any():       # far points on both sides
            whole.append(c)
    assert len(whole) >= 5
    if kind == "fisheye":       # its FOE is found to ~1 px only: the halves' planes differ by a few degrees
        return
    for c in whole:
        d = cam.unproject(c.pixels)[1]
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        n = np.linalg.svd(np.vstack([d, t]))[2][-1]                 # the best plane's normal
        assert abs(n @ t) < 0.01 and np.percentile(np.abs(d @ n), 90) < 0.005   # within ~0.3°


def test_a_densified_noisy_curve_gives_a_smooth_spline():
    """A translation curve densified by k-step matches: points 0.04 px apart along a line,
    jittered 0.02 px (both ways; so slightly out of order). Its spline stays within 0.15 px
    of the line (an interpolating spline through the raw points oscillates far more)."""
    from core.selfcal.flow_crossings import CurveSpline
    from core.selfcal.flow_curves import FlowCurve
    rng = np.random.default_rng(7)
    s = np.sort(rng.uniform(0, 120, 3000))
    direction, normal = np.array([0.8, 0.6]), np.array([-0.6, 0.8])
    px = 20 + s[:, None] * direction + rng.normal(0, 0.02, (len(s), 2))
    sp = CurveSpline.of(FlowCurve(px, "tr", hops=False))
    _, pts = sp.polyline(0.1)
    assert np.max(np.abs((pts - 20) @ normal)) < 0.15
    assert abs((pts[-1] - pts[0]) @ direction - 120) < 1.0
