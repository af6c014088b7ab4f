"""Step "Mixed cameras": the demo para + perspective pair, F estimated in the worker with the
wrong matches flagged, clicked points whose epipolar curves pass through their true
matches, pair edits with undo, the para self-calibration / calibration transfer against
the simulator's truth, and refusals given as messages."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QPoint, Qt  # noqa: E402

from app.main_window import MainWindow  # noqa: E402
from app.steps.mixed import DEMO_PAIR  # noqa: E402
from core.epipolar.pairfile import read_pairs  # noqa: E402

TRUTH = json.loads((DEMO_PAIR / "pair.json").read_text())["truth"]


@pytest.fixture
def page(win):
    p = win.page["mixed"]
    assert not p.showing_content() and "demo pair" in p.empty_label.text()
    win.go_to("mixed")
    assert p.open_demo_pair()
    assert p.showing_content()
    return p


def estimate(page, qtbot, ransac=True):
    page.fund.ransac_box.setChecked(ransac)
    page.estimate_f()
    assert page.busy() and page.estimate is None  # the work runs in the pool, not here
    qtbot.waitUntil(lambda: not page.busy(), timeout=90_000)  # slow on a loaded machine
    assert page.estimate is not None


def click(qtbot, page, side, u, v):
    """A real left click at image pixel (u, v), zoomed in so that it lands within 0.1 px."""
    view = page.view.views[side]
    view.vb.setRange(xRange=(u - 15, u + 15), yRange=(v - 15, v + 15), padding=0)
    qtbot.wait(20)
    p = page.view.scene_pos(side, u, v)
    qtbot.mouseClick(view.viewport(), Qt.MouseButton.LeftButton, pos=QPoint(round(p.x()), round(p.y())))


def distance_to_polylines(p, polylines):
    best = np.inf
    for P in polylines:
        a, b = P[:-1], P[1:]
        ab = b - a
        t = np.clip(((p - a) * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-300), 0, 1)
        best = min(best, float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1))))
    return best


def test_demo_pair_estimates_f_in_the_worker_and_flags_the_wrong_matches(page, qtbot):
    pairs, planes = read_pairs(DEMO_PAIR / "pairs.csv")
    assert len(page.pairs) == len(pairs) == 100 and (planes == -1).sum() == 8
    assert "4×3" in page.cameras.spec_label.text()
    estimate(page, qtbot)
    est = page.estimate
    assert est.fundamental.F.shape == (4, 3)
    np.testing.assert_array_equal(est.inliers, planes >= 0)
    s = est.summary()
    assert 0.1 < s["rms_px"] < 0.5  # 0.25 px noise on each coordinate
    rgb = page.view.views[1].points.rgb
    assert (rgb[planes == -1] == (230, 60, 60)).all() and (rgb[planes >= 0, 1] > 150).all()
    assert "92 / 100 inliers" in page.f_label.text() and "RMS" in page.f_label.text()
    assert "RMS" in page.badge()
    assert len(page.view.layer_polylines(1, "curves")) == 0
    # both para epipoles (images of the perspective centre and of its antipode) are drawn
    assert len(ep_markers(page, 1)) == 2 and len(ep_markers(page, 2)) == 1


def ep_markers(page, side):
    items = page.view.layers.get((side, "epipoles"), [])
    return np.vstack([np.column_stack(it.getData()) for it in items]) if items else np.zeros((0, 2))


@pytest.mark.parametrize("side, kind", [(1, "line"), (2, "circle")])
def test_a_click_draws_the_epipolar_curve_through_the_true_match(page, qtbot, side, kind):
    estimate(page, qtbot)
    pairs, planes = read_pairs(DEMO_PAIR / "pairs.csv")
    other = 3 - side
    for k in (3, 45, 80):
        assert planes[k] >= 0
        q, match = pairs[k, 2 * side - 2:2 * side], pairs[k, 2 * other - 2:2 * other]
        # zoomed in, 1.2 px is well off the drawn point: the click lands on the image
        q = q + np.array([1.0, -0.6])
        click(qtbot, page, side, *q)
        assert page.presenter.query is not None and page.presenter.query[0] == side
        np.testing.assert_allclose(page.presenter.query[1:], q, atol=0.2)
        curves = page.view.layer_polylines(other, "curves")
        assert curves, f"no curve drawn for pair {k}"
        assert kind in page.pick_label.text()
        # the curve of the clicked point passes within a few px of the true match (the click
        # is 1.2 px off the point); the point's own curve passes through it within the noise
        assert distance_to_polylines(match, curves) < 3.0
        page.show_curve(side, *pairs[k, 2 * side - 2:2 * side])
        assert distance_to_polylines(match, page.view.layer_polylines(other, "curves")) < 1.5


def test_add_move_and_delete_pairs_with_undo(page, qtbot):
    n = len(page.pairs)
    first = page.pairs[0].copy()
    page.corr.edit_radio.setChecked(True)
    click(qtbot, page, 1, 200.0, 150.0)
    assert page.presenter.pending is not None and len(page.pairs) == n
    click(qtbot, page, 2, 100.0, 400.0)
    assert len(page.pairs) == n + 1
    np.testing.assert_allclose(page.pairs[-1], [200, 150, 100, 400], atol=0.2)
    page.undo_stack.undo()
    assert len(page.pairs) == n
    page.undo_stack.redo()
    assert len(page.pairs) == n + 1
    page.view.select(0)
    page.delete_selected()
    assert len(page.pairs) == n and not np.allclose(page.pairs[0], first)
    page.presenter.move_point(2, 0, 10.0, 20.0)
    np.testing.assert_allclose(page.pairs[0, 2:], [10, 20])
    for _ in range(3):
        page.undo_stack.undo()
    assert len(page.pairs) == n
    np.testing.assert_allclose(page.pairs[0], first)
    assert page.ctx.state.dirty


def test_self_calibration_and_transfer_recover_the_simulator_intrinsics(page, qtbot, win):
    estimate(page, qtbot)
    t = TRUTH["para"]
    page.calib.plane_box.setCurrentIndex(page.calib.plane_box.findData(0))
    page.calibrate_from_homography()
    intr = page.presenter.para
    assert abs(intr.r - t["r"]) < 0.02 * t["r"]
    assert np.hypot(intr.x0 - t["x0"], intr.y0 - t["y0"]) < 15
    assert "true 230.00" in page.cal_label.text()
    assert page.view.layers.get((1, "calibration"))  # the recovered horizon circle is drawn
    page.calib.cx0.setValue(t["x0"])
    page.calib.cy0.setValue(t["y0"])
    page.calibrate_from_centre()
    assert abs(page.presenter.para.r - t["r"]) < 0.01 * t["r"]
    page.transfer_focal()
    f = float(page.cal_label.text().split("f = ")[1].split(" px")[0])
    assert abs(f - TRUTH["persp"]["f"]) < 0.06 * TRUTH["persp"]["f"]


def test_refusals_are_messages_with_the_reason(page, qtbot, win):
    page.calibrate_from_one_f()
    assert "estimate F first" in page.cal_label.text()
    estimate(page, qtbot)
    page.calibrate_from_one_f()
    assert "undetermined" in page.cal_label.text() and "one-parameter family" in page.cal_label.text()
    assert win.messages[-1][1].startswith("refused: one fundamental matrix")
    page.presenter.set_pairs(page.pairs[:5], np.zeros(5, int))
    page.calibrate_from_homography()
    assert "at least 6 points" in page.cal_label.text()
    page.set_kinds("para", "hyper")
    assert "only with a perspective view" in page.cameras.spec_label.text()
    assert not page.fund.estimate_btn.isEnabled() and page.estimate is None
    page.estimate_f()
    assert win.messages[-1][0] == "error" and "hyperbolic" in win.messages[-1][1]
    page.set_kinds("persp", "persp")
    page.transfer_focal()
    assert "needs a para-catadioptric and a perspective view" in page.cal_label.text()


def test_detected_boards_give_correspondences_consistent_with_the_pair(page, qtbot, win):
    page.presenter.set_pairs(np.zeros((0, 4)))
    page.detect()
    qtbot.waitUntil(lambda: not page.busy(), timeout=90_000)  # slow on a loaded machine
    assert len(page.pairs) == 92 and set(page.presenter.planes.tolist()) == {0, 1, 2}
    estimate(page, qtbot)
    assert page.estimate.inliers.all() and page.estimate.summary()["rms_px"] < 0.6


def test_the_pair_is_saved_with_the_session(page, win, qtbot, tmp_path):
    page.presenter.delete_pair(0)
    assert win.save_to(str(tmp_path / "s.raycal"))
    other = MainWindow(interactive=False, autosave_ms=3_600_000)
    qtbot.addWidget(other)
    assert other.open_session(str(tmp_path / "s.raycal"), ask=False)
    p2 = other.page["mixed"]
    assert p2.showing_content() and p2.kinds() == ("para", "persp")
    np.testing.assert_allclose(p2.pairs, page.pairs, atol=1e-4)
    np.testing.assert_array_equal(p2.presenter.planes, page.presenter.planes)
    assert p2.view.image_size(1) == (800, 600)


def test_everything_the_step_holds_is_saved_with_the_session(page, win, qtbot, tmp_path):
    """Issue #14 defect 8: the F estimate, the calibration results and every typed value
    (board specs, para parameters, centre, principal point, RANSAC options) come back."""
    estimate(page, qtbot)
    cal = page.calib
    page.corr.targets_edit.setText("chessboard:5x4:30mm, circles:4x11:20mm")
    for s, v in zip((cal.cx0, cal.cy0), (401.5, 299.25)):
        s.setValue(v)
    page.calibrate_from_centre()
    for s, v in zip((cal.pr, cal.px0, cal.py0, cal.kcx, cal.kcy),
                    (231.5, 398.25, 301.75, 320.25, 240.75)):
        s.setValue(v)
    page.transfer_focal()
    page.fund.threshold.setValue(2.25)
    page.fund.ransac_box.setChecked(False)
    text, para, est = page.cal_label.text(), page.presenter.para, page.estimate
    assert "f = " in text
    assert win.save_to(str(tmp_path / "s.raycal"))
    other = MainWindow(interactive=False, autosave_ms=3_600_000)
    qtbot.addWidget(other)
    assert other.open_session(str(tmp_path / "s.raycal"), ask=False)
    p2 = other.page["mixed"]
    c2 = p2.calib
    assert p2.corr.specs() == ["chessboard:5x4:30mm", "circles:4x11:20mm"]
    assert (c2.cx0.value(), c2.cy0.value()) == (401.5, 299.25)
    assert c2.para() == (231.5, 398.25, 301.75) and c2.principal() == (320.25, 240.75)
    assert not p2.fund.ransac_box.isChecked() and p2.fund.threshold.value() == 2.25
    assert (p2.presenter.ransac, p2.presenter.threshold) == (False, 2.25)
    assert p2.estimate is not None and not p2.presenter.stale
    np.testing.assert_allclose(p2.estimate.fundamental.F, est.fundamental.F, atol=1e-12)
    np.testing.assert_array_equal(p2.estimate.inliers, est.inliers)
    assert p2.estimate.summary()["rms_px"] == pytest.approx(est.summary()["rms_px"])
    assert "92 / 100 inliers" in p2.f_label.text() and "RMS" in p2.badge()
    assert (p2.presenter.status == page.presenter.status).all()
    assert p2.presenter.para == para
    assert p2.cal_label.text() == text
