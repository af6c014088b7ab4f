"""Step "Self-calibration" (flow curves): reachable without a target; the simulated demo's
hop chains shown and edited through the widget (real clicks select, shift-click merges,
the centre is dragged, Delete, mark closed) with every edit undone through the window's
Edit ▸ Undo; the step's state kept by the session; bad sequences refused with a reason;
the solver's result handed over as the model in use, compared with a grid calibration
of the same camera, a refusal shown as a message."""
from __future__ import annotations

import sys
import types

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QPoint, QPointF, Qt  # noqa: E402

from app.main_window import MainWindow  # noqa: E402
from app.steps.flowcal.presenter import MODEL_NAME  # noqa: E402
from core.selfcal.errors import SelfCalibrationError  # noqa: E402


@pytest.fixture
def page(win):
    p = win.page["flowcal"]
    assert not p.showing_content() and "simulated demo" in p.empty_label.text()
    win.go_to("flowcal")
    p.empty_button.click()                    # "Load simulated demo": no target, no images
    assert p.showing_content() and p.current == "rot1"
    return p


def click(qtbot, page, u, v, shift=False):
    """A real left click at image pixel (u, v), zoomed in around it."""
    ed = page.editor
    ed.vb.setRange(xRange=(u - 20, u + 20), yRange=(v - 20, v + 20), padding=0)
    qtbot.wait(20)
    p = ed.mapFromScene(ed.vb.mapViewToScene(QPointF(u, v)))
    mods = Qt.KeyboardModifier.ShiftModifier if shift else Qt.KeyboardModifier.NoModifier
    qtbot.mouseClick(ed.viewport(), Qt.MouseButton.LeftButton, mods, QPoint(round(p.x()), round(p.y())))


def curves(page, name="rot1"):
    return page.presenter.flows[name].curves


def test_the_demo_shows_hop_chains_and_theta(page):
    assert page.seq_list.count() == 3 and "translation" in page.seq_list.item(2).text()
    assert "Θ rot1: <b>4.000°" in page.thetas.text()    # Θ from the closed chains' hop counts
    assert "Θ rot2: <b>5.000°" in page.thetas.text()
    n_closed = sum(c.closed for c in curves(page))
    assert n_closed > 10
    x, _y = page.editor.closed_curves.getData()
    assert len(x) == sum(len(c.pixels) + 1 for c in curves(page) if c.closed)
    assert page.editor.centre.isVisible()
    np.testing.assert_allclose(page.editor.centre.pos(), page.presenter.flows["rot1"].centre, atol=1e-9)
    assert page.badge() == "3/3 flows"


def test_delete_merge_and_move_centre_are_undone_through_the_window(page, win, qtbot):
    original = page.presenter.flows["rot1"]
    c0, c1 = curves(page)[0], curves(page)[1]
    click(qtbot, page, *c0.pixels[2])
    assert page.editor.selected == 0 and page.editor.selected_pixel == 2
    assert "curve 0" in page.curve_info.text()
    page.delete_button.click()
    assert len(curves(page)) == len(original.curves) - 1 and curves(page)[0] is c1
    click(qtbot, page, *curves(page)[0].pixels[0])        # select (old curve 1)
    target = curves(page)[1]
    click(qtbot, page, *target.pixels[1], shift=True)      # shift-click: append that one
    merged = curves(page)[0]
    assert len(curves(page)) == len(original.curves) - 2
    assert len(merged.pixels) == len(c1.pixels) + len(target.pixels) and merged.edited
    ed = page.editor
    ed.centre.setPos(250.0, 170.0)
    ed.centre.sigPositionChangeFinished.emit(ed.centre)   # the end of a drag
    np.testing.assert_allclose(page.presenter.flows["rot1"].centre, [250.0, 170.0])
    assert win.act_undo.isEnabled() and "centre" in win.act_undo.text()
    for _ in range(3):
        win.act_undo.trigger()
    assert page.presenter.flows["rot1"] is original
    win.act_redo.trigger()
    assert len(curves(page)) == len(original.curves) - 1
    assert win.state.dirty


def test_delete_key_split_closed_and_refit(page, qtbot):
    n = len(curves(page))
    page.editor.select(3, 5)
    page.split_button.click()
    assert len(curves(page)) == n + 1 and len(curves(page)[3].pixels) == 5
    page.editor.setFocus()
    page.editor.select(3)
    qtbot.keyClick(page.editor, Qt.Key.Key_Delete)
    assert len(curves(page)) == n
    k = next(i for i, c in enumerate(curves(page)) if c.closed)
    page.editor.select(k)
    page.form.setCurrentText("auto")
    page.refit_button.click()
    fit = curves(page)[k].fit
    assert fit.form == "ellipse" and fit.rms < 0.5      # a pinhole's rotation flow curve is a conic
    page.form.setCurrentText("spline")
    page.refit_button.click()
    assert curves(page)[k].fit.form == "spline" and curves(page)[k].fit.knots is not None
    assert len(page.editor.fits.getData()[0]) > 100
    page.closed_box.click()                                # now open: Θ from the others
    assert not curves(page)[k].closed
    page.hop_count.setValue(20.0)
    page.closed_box.click()
    assert curves(page)[k].closed and curves(page)[k].hop_count == pytest.approx(20.0)
    from core.selfcal.flow import theta_from_hop_counts
    counts = [c.hop_count for c in curves(page) if c.closed]
    assert sorted(set(counts)) == [20.0, 90.0]
    expected = np.degrees(theta_from_hop_counts(counts))   # as the matching computes it
    assert page.presenter.thetas()[0][1] == pytest.approx(expected, abs=1e-9)
    assert abs(expected - 4.0) < 1e-9                     # the lone 20-hop count is an outlier
    assert f"Θ rot1: <b>{expected:.3f}°" in page.thetas.text()


def test_refused_edits_leave_the_flow_and_say_why(page, win):
    before = page.presenter.flows["rot1"]
    page.presenter.split_curve("rot1", 0, 1)
    assert page.presenter.flows["rot1"] is before and not page.undo_stack.canUndo()
    assert win.messages[-1][0] == "error" and "splits at" in win.messages[-1][1]


def test_the_step_is_kept_by_the_session(page, win, qtbot, tmp_path):
    page.presenter.delete_curve("rot1", 0)
    page.presenter.refit("rot1", 1, "spline")
    page.presenter.refit("rot1", 2, "ellipse")
    page.presenter.move_centre("rot2", 280.0, 150.0)
    page.presenter.redraw_curve("trans", 0, [[10.0, 10.0], [50.0, 30.0], [90.0, 60.0]])
    assert win.save_to(str(tmp_path / "s.raycal"))
    other = MainWindow(interactive=False, autosave_ms=3_600_000)
    qtbot.addWidget(other)
    assert other.open_session(str(tmp_path / "s.raycal"), ask=False)
    p2 = other.page["flowcal"].presenter
    assert [s.name for s in p2.sequences] == ["rot1", "rot2", "trans"] and p2.image_size == (480, 360)
    for name, f in page.presenter.flows.items():
        g = p2.flows[name]
        assert (g.kind, g.theta is None, len(g.curves)) == (f.kind, f.theta is None, len(f.curves))
        for a, b in zip(f.curves, g.curves):
            np.testing.assert_allclose(b.pixels, a.pixels, atol=1e-12)
            assert (a.hops, a.closed, a.edited, a.hop_count) == (b.hops, b.closed, b.edited, b.hop_count)
            assert (a.fit is None) == (b.fit is None)
            if a.fit is not None:
                assert (a.fit.form, a.fit.rms) == (b.fit.form, b.fit.rms)
                np.testing.assert_allclose(b.fit.params, a.fit.params, atol=1e-12)
    knots = p2.flows["rot1"].curves[1].fit.knots
    np.testing.assert_allclose(knots, page.presenter.flows["rot1"].curves[1].fit.knots, atol=1e-12)
    np.testing.assert_allclose(p2.flows["rot2"].centre, [280.0, 150.0])
    assert p2.flows["trans"].curves[0].edited and not p2.flows["trans"].curves[0].hops
    assert other.page["flowcal"].showing_content()


def test_a_damaged_saved_step_is_refused_whole(ctx):
    from app.steps.flowcal.presenter import FlowcalPresenter
    p = FlowcalPresenter(ctx)
    ctx.state.settings["flowcal"] = {"version": 1, "sequences": [{"name": "rot1", "kind": "spin"}]}
    ctx.state.reset.emit()
    assert not p.has_input()
    assert ctx.messages[-1][0] == "error" and "not restored" in ctx.messages[-1][1]


def test_bad_sequences_are_refused_with_the_reason(page, win, tmp_path):
    import cv2
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    cv2.imwrite(str(a), np.zeros((100, 120), np.uint8))
    cv2.imwrite(str(b), np.zeros((100, 120), np.uint8))
    p = page.presenter
    assert p.add_sequence([str(a)], "rotation") is None and "at least 2" in win.messages[-1][1]
    assert p.add_sequence([str(a), str(b)], "spin") is None and "unknown motion" in win.messages[-1][1]
    assert p.add_sequence([str(a), str(b)], "rotation") is None and "one camera" in win.messages[-1][1]
    assert p.add_sequence([str(a), str(tmp_path / "gone.png")], "rotation") is None
    assert "gone.png" in win.messages[-1][1]
    win.state.new()
    assert p.add_sequence([str(tmp_path)], "translation") == "tr1"   # a folder: its images
    assert p.sequence("tr1").paths == (str(a), str(b)) and p.image_size == (120, 100)
    assert "not computed" in page.seq_list.item(0).text()


class FakeResult:
    """What self_calibrate_flow returns, as far as the step reads it."""

    def __init__(self, model):
        self.model, self.ambiguity = model, "rotation"
        self.warnings = ("Θ of rot2 rests on 3 closed chains",)

    def report(self):
        return {"motions": 3, "ambiguity": "rotation", "rays": [1, 2]}


def _solver(monkeypatch, fn):
    import core.selfcal
    monkeypatch.setattr(core.selfcal, "self_calibrate_flow", fn, raising=False)


def test_the_solved_model_is_handed_over_and_compared(page, win, qtbot, monkeypatch):
    from app.steps.flowcal.demo import demo_flows
    from core.calib import Calibration
    from scipy.spatial.transform import Rotation

    cam, _ = demo_flows()
    R = Rotation.from_rotvec([0.1, -0.2, 0.3])

    class Rotated:                       # the true camera up to a global rotation
        image_size, kind = cam.image_size, "central"

        def unproject(self, px):
            o, d = cam.unproject(px)
            return o, R.apply(d)

        def to_dict(self):
            return cam.to_dict()

    win.state.set_calibration("pinhole", Calibration(cam, "camera", (), np.zeros((0, 3, 3)),
                                                     np.zeros((0, 3)), {}, {}, {}))
    seen = {}

    def solve(motions, size, *, progress=None, cancel=None):
        seen["motions"], seen["size"] = [m.name for m in motions], size
        return FakeResult(Rotated())
    _solver(monkeypatch, solve)
    page.solve_button.click()
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=60_000)
    assert seen == {"motions": ["rot1", "rot2", "trans"], "size": (480, 360)}
    assert win.state.chosen == MODEL_NAME and win.state.calibrations[MODEL_NAME].model is not None
    assert "ambiguity: rotation" in page.report.toPlainText()
    assert "⚠ Θ of rot2" in page.report.toPlainText()
    diff = page.diff_map.values
    assert np.isfinite(diff).sum() > 100 and np.nanmax(diff) < 1e-6   # exact after the rotation
    assert "vs pinhole" in page.diff_map.plot.titleLabel.text
    assert page.badge() == "self-calibrated" and "edited since" not in page.summary.text()
    page.presenter.delete_curve("rot1", 0)
    assert page.presenter.stale and "edited since" in page.summary.text()
    page.undo_stack.undo()
    scene = page.presenter.cone_scene("rot1", 1)
    assert scene["axis"] is not None and 7 <= len(scene["grids"]) <= 8
    (k,) = scene["highlight"]
    assert scene["labels"][k].endswith("°") and len(scene["frustum"][1]) == len(curves(page)[1].pixels)
    assert page.presenter.cone_scene("trans")["axis"] is None
    # rotation 1's axis seen through the model: the true axis, rotated
    from app.steps.flowcal.demo import ALPHA_DEG, MAX_CONE_DEG
    from core.sim.flow_truth import metric_flows
    _flows, a1, _a2 = metric_flows(cam, np.radians(ALPHA_DEG), max_cone=np.radians(MAX_CONE_DEG), seed=0)
    assert abs(scene["axis"][1] @ R.apply(a1) - 1) < 1e-6


def test_a_refusal_is_a_message(page, win, qtbot, monkeypatch):
    def refuse(motions, size, **kw):
        raise SelfCalibrationError("rotations about a single axis: the cone offsets are free")
    _solver(monkeypatch, refuse)
    page.solve_button.click()
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=60_000)
    assert page.presenter.refused and MODEL_NAME not in win.state.calibrations
    assert "single axis" in page.summary.text() and "Traceback" not in page.summary.text()
    assert win.messages[-1] == ("error", "self-calibration refused: rotations about a single "
                                         "axis: the cone offsets are free")


def test_flow_curves_are_computed_in_the_background_with_cancel(page, win, qtbot, monkeypatch,
                                                                tmp_path):
    import threading

    import cv2
    from app.steps.flowcal.demo import demo_flows
    flows = {f.kind: f for f in demo_flows()[1]}
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"f{k}.png"), np.full((360, 480), 60 * k, np.uint8))
    gate = threading.Event()
    calls = []

    def motion_flow(images, kind, name, *, progress=None, cancel=None):
        calls.append((len(images), kind, name))
        gate.wait(10)
        if cancel is not None and cancel.is_set():
            from core.jobs import Cancelled
            raise Cancelled()
        return flows[kind]

    def motion_flows(sequences, *, progress=None, cancel=None):
        return [motion_flow(im, kind, name, progress=progress, cancel=cancel) for im, kind, name in sequences]
    monkeypatch.setitem(sys.modules, "core.selfcal.flow", types.SimpleNamespace(motion_flows=motion_flows))
    win.state.new()
    assert page.presenter.add_sequence([str(tmp_path)], "rotation") == "rot1"
    page.run_control.run_btn.click()
    assert page.run_control.cancel_btn.isEnabled()
    page.run_control.cancel_btn.click()
    gate.set()
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=30_000)
    assert "rot1" not in page.presenter.flows and page.summary.text() == "Cancelled."
    page.run_control.run_btn.click()
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=30_000)
    assert calls[-1] == (3, "rotation", "rot1") and page.presenter.flows["rot1"] is flows["rotation"]
    assert f"{len(flows['rotation'].curves)} curves" in page.seq_list.item(0).text()


@pytest.mark.slow
def test_the_demo_runs_to_a_model_that_agrees_with_a_grid_calibration(page, win, qtbot):
    """No stub: the demo's flow curves solved in the worker; the model is the one in use
    (Perspective views gets it); a chessboard calibration of the same simulated camera
    (pinhole model, 0.1 px noise) is in the session, and the ray-angle map between the two
    after the best rotation is small everywhere the self-calibration has rays."""
    from app.steps.flowcal.demo import demo_flows
    from core.calib.compare import calibrate
    from core.sim import observe_sparse, planar_grid, random_poses

    cam, _ = demo_flows()
    ids, pts = planar_grid(9, 6, 25.0)
    R, t = random_poses(cam, pts, 8, seed=1)
    scene = observe_sparse(cam, ids, pts, R, t, noise_px=0.1, seed=2, target="chessboard:9x6:25mm")
    win.state.set_calibration("pinhole", calibrate(scene.matches, "pinhole", image_size=cam.image_size))
    page.solve_button.click()
    assert page.run_control.cancel_btn.isEnabled()
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=300_000)
    assert not [m for m in win.messages if m[0] == "error"]
    assert win.state.chosen == MODEL_NAME
    assert win.page["perspective"].presenter.model()[0] == MODEL_NAME
    assert "algorithm: metric" in page.report.toPlainText()
    name, diff = page.presenter.difference_map()
    v = diff.values[np.isfinite(diff.values)]
    assert name == "pinhole" and len(v) > 300
    assert np.median(v) < 0.05 and np.percentile(v, 95) < 0.2        # degrees
    assert "median" in page.diff_map.note.text()


@pytest.mark.slow
def test_image_sequences_run_to_a_model_in_the_background(win, qtbot, tmp_path):
    """No stub: rendered sequences added per motion with their type, flow curves computed
    in the worker (progress shown), then solved: the model is the one in use."""
    from app.steps.flowcal.demo import demo_flows, render_sequences
    from core.sim.flow_truth import ray_errors

    page = win.page["flowcal"]
    win.go_to("flowcal")
    seqs = render_sequences(tmp_path, size=(320, 240))
    p = page.presenter
    for name, kind, _paths in seqs:
        assert p.add_sequence([str(tmp_path / name)], kind) is not None
    assert [s.name for s in p.sequences] == ["rot1", "rot2", "tr1"]
    assert page.run_control.run_btn.isEnabled() and not page.solve_button.isEnabled()
    progress = []
    p.control.progress.connect(lambda d, t, m: progress.append(m))
    page.run_control.run_btn.click()
    qtbot.waitUntil(lambda: p.job is None, timeout=300_000)
    assert set(p.flows) == {"rot1", "rot2", "tr1"} and any("rot2" in m for m in progress)
    assert p.thetas()[0][1] == pytest.approx(4.0, abs=0.02) and p.thetas()[1][1] == pytest.approx(5.0, abs=0.02)
    page.solve_button.click()
    qtbot.waitUntil(lambda: p.job is None, timeout=300_000)
    assert win.state.chosen == MODEL_NAME and not [m for m in win.messages if m[0] == "error"]
    cam, _ = demo_flows((320, 240))
    err = np.degrees(ray_errors(cam, p.result.pixels, p.result.directions))
    assert np.median(err) < 0.4


def _reopen(win, qtbot, path):
    assert win.save_to(str(path))
    other = MainWindow(interactive=False, autosave_ms=3_600_000)
    qtbot.addWidget(other)
    assert other.open_session(str(path), ask=False)
    other.go_to("flowcal")
    return other.page["flowcal"]


def test_the_last_solve_is_kept_by_the_session(page, win, qtbot, monkeypatch, tmp_path):
    from app.steps.flowcal.demo import demo_flows
    cam, _ = demo_flows()
    _solver(monkeypatch, lambda motions, size, **kw: FakeResult(cam))
    page.solve_button.click()
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=60_000)
    text = page.report.toPlainText()
    assert "ambiguity: rotation" in text
    p2 = _reopen(win, qtbot, tmp_path / "s.raycal")
    assert p2.presenter.result is None and p2.report.toPlainText() == text     # shown again
    assert p2.badge() == "self-calibrated" and "Self-calibrated" in p2.summary.text()
    assert p2.presenter.model() is not None                 # the session's selfcal-flow model
    p2.presenter.delete_curve("rot1", 0)
    assert "edited since" in p2.summary.text()
    p3 = _reopen(p2.window(), qtbot, tmp_path / "t.raycal")
    assert p3.presenter.stale and "edited since" in p3.summary.text()
    assert p3.report.toPlainText() == text


def test_a_refused_solve_is_kept_and_a_damaged_one_refused(page, win, qtbot, monkeypatch, tmp_path):
    from app.steps.flowcal import saved

    def refuse(motions, size, **kw):
        raise SelfCalibrationError("two rotations without a translation")
    _solver(monkeypatch, refuse)
    page.solve_button.click()
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=60_000)
    p2 = _reopen(win, qtbot, tmp_path / "s.raycal")
    assert p2.presenter.refused and "without a translation" in p2.summary.text()
    assert p2.badge() != "self-calibrated"
    d = dict(win.state.settings["flowcal"])
    for bad in ({"report": 3}, {"report": "x", "refused": False, "ambiguity": None},
                {"report": "x", "refused": True, "ambiguity": "affine"}, {"report": "x", "stale": 1,
                                                                          "ambiguity": "rotation"}):
        with pytest.raises(saved.Malformed):
            saved.read_solve({**d, "solve": bad})
    assert saved.read_solve({k: v for k, v in d.items() if k != "solve"}) is None   # older sessions
    win.state.settings["flowcal"] = {**d, "solve": {"report": "x", "ambiguity": "metric"}}
    win.state.reset.emit()
    assert not page.presenter.has_input() and "not restored" in win.messages[-1][1]
