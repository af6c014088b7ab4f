"""The mixed-cameras presenter without a window: the demo pair, F estimated in the job
runner's pool and announced by ``result_ready``, undoable edits, the calibration tools
against the simulator's truth, refusals as signals, and the saved GUI state."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.jobs import JobRunner  # noqa: E402
from app.state import SessionState  # noqa: E402
from app.steps.mixed import DEMO_PAIR, MixedPresenter  # noqa: E402
from core.epipolar.pairfile import read_pairs  # noqa: E402

TRUTH = json.loads((DEMO_PAIR / "pair.json").read_text())["truth"]


class Recorder:
    """The presenter's messages, in order: ("info" | "failed" | "calibrated", text)."""

    def __init__(self, p: MixedPresenter):
        self.items: list[tuple[str, str]] = []
        self.busy: list[bool] = []
        p.info.connect(lambda t: self.items.append(("info", t)))
        p.failed.connect(lambda t: self.items.append(("failed", t)))
        p.calibrated.connect(lambda t, refused: self.items.append(("calibrated", t))
                             if not refused else self.items.append(("refused", t)))
        p.busy_changed.connect(self.busy.append)

    def last(self, kind: str) -> str:
        return [t for k, t in self.items if k == kind][-1]


@pytest.fixture
def demo(qtbot):
    state = SessionState()
    runner = JobRunner()
    p = MixedPresenter(state, runner)
    rec = Recorder(p)
    assert p.open_demo()
    yield p, rec
    runner.wait(60_000)


def estimate(p, qtbot):
    with qtbot.waitSignal(p.result_ready, timeout=90_000) as got:
        assert p.estimate_f()
        assert p.busy() and p.estimate is None  # the work runs in the pool
    qtbot.waitUntil(lambda: not p.busy(), timeout=10_000)
    return got.args[0]


def test_demo_pair_estimates_f_in_the_background_and_announces_it(demo, qtbot):
    p, rec = demo
    pairs, planes = read_pairs(DEMO_PAIR / "pairs.csv")
    assert p.kinds == ("para", "persp") and p.image_size(1) == (800, 600)
    np.testing.assert_allclose(p.pairs, pairs)
    assert p.spec_line()[1] and "4×3" in p.spec_line()[0] and p.f_text().startswith("No F yet")
    est = estimate(p, qtbot)
    assert est is p.estimate and est.fundamental.F.shape == (4, 3)
    np.testing.assert_array_equal(est.inliers, planes >= 0)  # the 8 wrong matches flagged
    assert 0.1 < est.summary()["rms_px"] < 0.5  # 0.25 px noise on each coordinate
    assert (p.status == 2).sum() == 8 and np.isfinite(p.resid).all()
    assert rec.busy == [True, False] and rec.last("info").startswith("F estimated: 92/100")
    assert "92 / 100 inliers" in p.f_text() and "RMS" in p.badge()
    assert len(p.epipoles(1)) == 2 and len(p.epipoles(2)) == 1


def test_curves_of_a_query_pass_through_the_true_match(demo, qtbot):
    p, _ = demo
    estimate(p, qtbot)
    u, v = p.pairs[10, 2:]
    assert p.show_curve(2, u, v) == "circle" and p.query == (2, u, v)
    [(side, curve)] = p.curves(selected=None)
    assert side == 1 and curve.kind == "circle"
    d = min(np.linalg.norm(P - p.pairs[10, :2], axis=1).min() for P in curve.polylines)
    assert d < 1.5
    centre, radius = p.rim(1)
    assert centre == (400.0, 300.0) and radius == 360.0 and p.rim(2) is None
    p.select_pair(4)
    assert p.query is None and [s for s, _ in p.curves(4)] == [2, 1]


def test_edits_are_undoable_and_drop_the_status(demo):
    p, _ = demo
    n = len(p.pairs)
    p.click_to_add(1, 200.0, 150.0)
    assert p.pending == (1, 200.0, 150.0) and len(p.pairs) == n
    p.click_to_add(2, 100.0, 400.0)
    assert p.pending is None and len(p.pairs) == n + 1
    np.testing.assert_allclose(p.pairs[-1], [200, 150, 100, 400])
    p.move_point(1, 0, 5.0, 6.0)
    p.delete_pair(1)
    assert len(p.pairs) == n and p.state.dirty
    for _ in range(3):
        p.undo_stack.undo()
    np.testing.assert_allclose(p.pairs, read_pairs(DEMO_PAIR / "pairs.csv")[0])


def test_calibration_recovers_the_simulator_intrinsics(demo, qtbot):
    p, rec = demo
    estimate(p, qtbot)
    t = TRUTH["para"]
    p.calibrate_from_homography(0)
    assert abs(p.para.r - t["r"]) < 0.02 * t["r"]
    assert np.hypot(p.para.x0 - t["x0"], p.para.y0 - t["y0"]) < 15
    assert "true 230.00" in rec.last("calibrated")
    p.calibrate_from_centre(t["x0"], t["y0"])
    assert abs(p.para.r - t["r"]) < 0.01 * t["r"]
    p.transfer_focal((p.para.r, p.para.x0, p.para.y0), (TRUTH["persp"]["cx"], TRUTH["persp"]["cy"]))
    f = float(rec.last("calibrated").split("f = ")[1].split(" px")[0])
    assert abs(f - TRUTH["persp"]["f"]) < 0.06 * TRUTH["persp"]["f"]


def test_refusals_are_signals_with_the_reason(demo, qtbot):
    p, rec = demo
    p.calibrate_from_one_f()
    assert rec.last("refused") == "estimate F first"
    estimate(p, qtbot)
    p.calibrate_from_one_f()
    assert "one-parameter family" in rec.last("refused")
    assert rec.last("info").startswith("refused: one fundamental matrix")
    p.set_pairs(p.pairs[:5], np.zeros(5, int))
    assert not p.estimate_f() and "needs at least" in rec.last("failed")
    p.calibrate_from_homography(0)
    assert "at least 6 points" in rec.last("refused")
    p.set_kinds("para", "hyper")
    assert not p.spec_line()[1] and "only with a perspective view" in p.spec_line()[0]
    assert not p.estimate_f() and "hyperbolic" in rec.last("failed")
    with pytest.raises(ValueError, match="unknown camera kind 'fisheye'"):
        p.set_kinds("fisheye", "persp")


def test_gui_state_round_trip_and_malformed_state_is_ignored(demo, tmp_path):
    p, rec = demo
    p.delete_pair(0)
    d = json.loads(json.dumps(p.gui_state()))
    other = MixedPresenter(SessionState(), JobRunner())
    other.restore_gui_state(d)
    assert other.kinds == ("para", "persp") and other.image_size(2) == (640, 480)
    np.testing.assert_allclose(other.pairs, p.pairs, atol=1e-4)
    np.testing.assert_array_equal(other.planes, p.planes)
    for bad in ({"kinds": ["para"]}, dict(d, pairs=[[1, 2, "x", 4]]), dict(d, planes="0")):
        fresh = MixedPresenter(SessionState(), JobRunner())
        fresh.restore_gui_state(bad)
        assert fresh.kinds == ("persp", "persp") and len(fresh.pairs) == 0
    assert p.export_pairs(tmp_path / "out.csv") and other.import_pairs(tmp_path / "out.csv")
    np.testing.assert_allclose(other.pairs, p.pairs, atol=1e-4)
    assert not other.import_pairs(tmp_path / "none.csv")
    p.state.reset.emit()
    assert p.paths == [None, None] and len(p.pairs) == 0 and p.gui_state() == {}


def test_saved_results_round_trip_and_a_malformed_one_is_ignored_whole(demo, qtbot):
    p, rec = demo
    estimate(p, qtbot)
    p.calibrate_from_centre(TRUTH["para"]["x0"], TRUTH["para"]["y0"])
    d = json.loads(json.dumps(p.gui_state({"para": (1, 2, 3), "targets": ["chessboard:5x4:30mm"]})))
    assert d["version"] == 2
    other = MixedPresenter(SessionState(), JobRunner())
    got = []
    other.inputs_suggested.connect(got.append)
    other.restore_gui_state(d)
    np.testing.assert_allclose(other.estimate.fundamental.F, p.estimate.fundamental.F)
    assert other.para == p.para and other.calibration_text == p.calibration_text
    assert got[-1] == {"para": (1.0, 2.0, 3.0), "targets": ["chessboard:5x4:30mm"]}
    bad_estimate = json.loads(json.dumps(d))
    bad_estimate["results"]["estimate"]["F"] = [[1, 2], [3, 4]]
    for bad in (dict(d, version=3), bad_estimate, dict(d, inputs={"para": [1, 2]}),
                dict(d, results={"para": "x"})):
        fresh = MixedPresenter(SessionState(), JobRunner())
        notes = []
        fresh.info.connect(notes.append)
        fresh.restore_gui_state(bad)
        assert fresh.estimate is None and len(fresh.pairs) == 0 and fresh.para is None
        assert "saved state is ignored" in notes[-1]


def test_transfer_warns_when_f_is_ill_conditioned(demo, qtbot):
    """Issue #14 defect 8: on the demo the para from plane 0's homography (centre ~11 px off)
    transfers to f ≈ 730 px for a true 500 — and 1 px of para error moves f by ~4.5 %: warned.
    With the same calibration routes well conditioned (exact simulated pair): no warning."""
    p, rec = demo
    estimate(p, qtbot)
    p.calibrate_from_homography(0)
    p.transfer_focal((p.para.r, p.para.x0, p.para.y0), (TRUTH["persp"]["cx"], TRUTH["persp"]["cy"]))
    text = rec.last("calibrated")
    f = float(text.split("f = ")[1].split(" px")[0])
    assert abs(f / TRUTH["persp"]["f"] - 1) > 0.3 and "unreliable" in text


def test_transfer_on_an_exact_well_conditioned_pair_has_no_warning():
    from types import SimpleNamespace

    from app.steps.mixed import calibration
    from core import epipolar as ep
    from core.epipolar.synthetic import demo_cameras
    cams = demo_cameras()
    para, persp = cams["para"], cams["persp"]
    est = SimpleNamespace(fundamental=ep.fundamental_from_cameras(persp, para))
    out = calibration.focal_transfer(est, ("persp", "para"), (para.r, para.x0, para.y0),
                                     (320.0, 240.0), {"persp": {"f": 800.0}})
    assert not out.refused and "unreliable" not in out.text
    assert abs(float(out.text.split("f = ")[1].split(" px")[0]) - 800.0) < 0.01
