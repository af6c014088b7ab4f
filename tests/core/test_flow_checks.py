"""Degenerate and restricted motions (docs/algorithms.md §10.2, §10.4 items 6–7): refused
with a one-line reason or warned."""
import math

import numpy as np
import pytest

from core.geometry import unit
from core.selfcal import SelfCalibrationError, self_calibrate_flow
from core.selfcal.flow_checks import collinear, metric_warnings, plan_motions
from core.selfcal.flow_curves import MotionFlow
from core.sim import make_camera
from core.sim.flow_truth import affine_flows, metric_flows

CAM = make_camera("fisheye", seed=1)
SIZE = CAM.image_size
TS = unit(np.array([[0.1, 0.05, 1], [0.5, 0.1, 1], [-0.2, 0.4, 1], [0.05, -0.35, 1]]))


@pytest.fixture(scope="module")
def metric():
    return metric_flows(CAM, math.radians(20), max_cone=math.radians(40), cone_step=math.radians(5))[0]


def _refused(motions, match):
    with pytest.raises(SelfCalibrationError, match=match) as e:
        self_calibrate_flow(motions, SIZE)
    assert "\n" not in str(e.value)


def _replace(m: MotionFlow, **kw) -> MotionFlow:
    d = dict(name=m.name, kind=m.kind, curves=m.curves, centre=m.centre, theta=m.theta)
    d.update(kw)
    return MotionFlow(**d)


def test_the_metric_plan_takes_the_first_rotation_with_a_closed_curve(metric):
    r1, r2, tr = metric
    plan = plan_motions([tr, r1, r2], SIZE)
    assert plan.algorithm == "metric" and plan.rot1.name == "rot1" and plan.rot2.name == "rot2"
    assert not plan.warnings
    no_closed = _replace(r2, curves=tuple(type(c)(c.pixels, c.motion) for c in r2.curves))
    assert plan_motions([no_closed, tr, r1], SIZE).rot1.name == "rot1"


def test_single_rotation_axis_is_refused(metric):
    r1, _, tr = metric
    _refused([r1], "single rotation axis")
    _refused([r1, tr], "single rotation axis")


def test_parallel_axes_are_refused(metric):
    r1, r2, tr = metric
    near = _replace(r2, centre=np.asarray(r1.centre) + [1.0, 0.5])
    _refused([r1, near, tr], "parallel")
    assert metric_warnings(math.radians(1.0)) and not metric_warnings(math.radians(10))


def test_no_closed_flow_curve_is_refused(metric):
    r1, r2, tr = metric
    open_ = tuple(type(c)(c.pixels, c.motion, hops=True) for c in r1.curves)
    open2 = tuple(type(c)(c.pixels, c.motion, hops=True) for c in r2.curves)
    _refused([_replace(r1, curves=open_), _replace(r2, curves=open2), tr], "no rotation has a closed")


def test_rotation_whose_axis_misses_the_image_is_refused(metric):
    r1, r2, tr = metric
    _refused([r1, _replace(r2, centre=None), tr], "does not pierce the image")


def test_two_rotations_without_translation_are_refused(metric):
    r1, r2, _ = metric
    _refused([r1, r2], "without a translation")


def test_too_few_curves_are_refused(metric):
    r1, r2, tr = metric
    _refused([r1, r2, _replace(tr, curves=tr.curves[:1])], "too few flow curves")
    _refused([r1, r2, _replace(tr, curves=())], "has no flow curves")


def test_bad_motions_are_refused(metric):
    r1, r2, tr = metric
    _refused([], "no motions")
    with pytest.raises(SelfCalibrationError, match="unknown motion kind"):
        _replace(r2, kind="spiral")
    _refused([r1, _replace(r2, name="rot1"), tr], "distinct")


@pytest.fixture(scope="module")
def translations():
    return affine_flows(CAM, TS, seed=0)


def test_translations_only_need_four(translations):
    _refused(list(translations[:3]), "needs 4 translations")


def test_foe_outside_the_image_is_refused(translations):
    moved = _replace(translations[2], centre=np.array([-50.0, 10.0]))
    _refused([*translations[:2], moved, translations[3]], "outside the image")


def test_collinear_translation_directions_are_refused():
    ts = TS.copy()
    ts[3] = unit(ts[0] + ts[1])                    # in the plane of t1 and t2
    flows = affine_flows(CAM, ts, seed=0)
    assert collinear(flows) == [("trans1", "trans2", "trans4")]
    _refused(list(flows), "collinear directions")


def test_a_fifth_translation_replaces_a_collinear_one():
    ts = np.vstack([TS[:3], unit(TS[0] + TS[1]), TS[3]])
    plan = plan_motions(affine_flows(CAM, ts, seed=0), SIZE)
    assert plan.algorithm == "affine"
    assert any("collinear" in w for w in plan.warnings) and any("3×3" in w for w in plan.warnings)
    assert {t.name for t in plan.translations[:4]} == {"trans1", "trans2", "trans3", "trans5"}
