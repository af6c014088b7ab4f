"""self_calibrate_flow: the entry point of the GUI step and the command (docs/algorithms.md §8)."""
import json
import math
import threading

import numpy as np
import pytest

from core.jobs import Cancelled
from core.models import model_from_dict
from core.selfcal import FlowSelfCalibration, self_calibrate_flow
from core.sim import make_camera
from core.sim.flow_truth import metric_flows, ray_errors


@pytest.fixture(scope="module")
def scene():
    cam = make_camera("fisheye", seed=5)
    flows, _, _ = metric_flows(cam, math.radians(25), max_cone=math.radians(50),
                               cone_step=math.radians(4))
    return cam, flows


def test_result_model_report_and_progress(scene):
    cam, flows = scene
    calls = []
    res = self_calibrate_flow(flows, cam.image_size, progress=lambda *a: calls.append(a))
    assert isinstance(res, FlowSelfCalibration) and res.ambiguity == "rotation"
    assert [c[:2] for c in calls] == [(1, 3), (2, 3), (3, 3)]
    assert res.pixels.shape == (len(res.directions), 2)
    assert np.allclose(np.linalg.norm(res.directions, axis=1), 1)
    rep = json.loads(json.dumps(res.report()))
    assert rep["ambiguity"] == "rotation" and rep["rays"] == len(res.pixels)
    assert rep["alpha_deg"] == pytest.approx(25.0, abs=0.1)
    assert set(rep["theta_deg"]) == {"rot1", "rot2"}
    m = res.model
    assert m.kind == "central" and np.allclose(m.center, 0)
    again = model_from_dict(json.loads(json.dumps(m.to_dict())))
    px = res.pixels[::50]
    assert np.allclose(again.unproject(px)[1], m.unproject(px)[1], atol=1e-12)
    assert ray_errors(cam, px, m.unproject(px)[1]).max() < 1e-6


def test_cancel_before_work_raises(scene):
    cam, flows = scene
    ev = threading.Event()
    ev.set()
    with pytest.raises(Cancelled):
        self_calibrate_flow(flows, cam.image_size, cancel=ev)


def test_cancel_during_work_raises(scene):
    cam, flows = scene
    ev = threading.Event()
    with pytest.raises(Cancelled):
        self_calibrate_flow(flows, cam.image_size, progress=lambda *a: ev.set(), cancel=ev)
