"""A whole workbench session on the bundled demo, driven through the window's pages.

open the demo → detect → move a point, undo, redo → reject an image → calibrate
(generic central) and step the chain → compare a model and choose it → perspective
view, move a slider → export rays, model and undistorted images → save → close →
reopen and find everything as it was. Assertions are on the data and the files.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import Qt  # noqa: E402

from app.main_window import MainWindow  # noqa: E402
from core.matches import AUTO, EDITED, REJECTED  # noqa: E402

N_IMAGES = 6  # of the demo's 10, to keep the run short


def wait_idle(qtbot, win, timeout_s=240):
    qtbot.waitUntil(lambda: not win.runner.busy(), timeout=int(timeout_s * 1000))


@pytest.fixture
def make_window(qtbot, tmp_path, monkeypatch):
    monkeypatch.setenv("RAYCAL_HOME", str(tmp_path / "home"))
    made = []

    def make():
        w = MainWindow(interactive=False, autosave_ms=3_600_000)
        qtbot.addWidget(w)
        w.show()
        made.append(w)
        return w

    yield make
    for w in made:
        w.runner.cancel_all()
        w.runner.wait(30_000)


@pytest.mark.slow
def test_whole_session_on_the_demo(make_window, qtbot, tmp_path):
    win = make_window()
    st = win.state

    # open the demo: images and target chosen, nothing detected yet
    assert win.open_demo("ros_fisheye")
    images = win.page["images"]
    assert len(st.image_paths) == 10 and st.settings["target"] == "chessboard:8x6:25mm"
    assert images.target_spec() == "chessboard:8x6:25mm"
    for i in range(N_IMAGES, 10):
        images.list.item(i).setSelected(True)
    images.remove_selected()
    assert len(st.image_paths) == N_IMAGES and st.dirty

    # detect in the background
    images.detect()
    assert images.presenter.control.busy() and not images.run_control.run_btn.isEnabled()
    wait_idle(qtbot, win)
    ms = st.matches
    assert len(ms) == N_IMAGES
    assert all(im.detection == "ok" and len(im) == 48 for im in ms.images.values())
    assert ms.image_size == (800, 503)

    # review: move a point, undo, redo
    review = win.page["review"]
    win.go_to("review")
    ids = ms.ids()
    review.show_image(ids[0])
    before = ms[ids[0]].pixels[7].copy()
    assert review.move_point(7, before[0] + 1.5, before[1] - 0.75)
    np.testing.assert_allclose(ms[ids[0]].pixels[7], before + [1.5, -0.75])
    assert ms[ids[0]].point_status[7] == EDITED
    assert "*" in win.windowTitle() and win.isWindowModified()
    win.act_undo.trigger()
    np.testing.assert_array_equal(ms[ids[0]].pixels[7], before)
    assert ms[ids[0]].point_status[7] == AUTO
    win.act_redo.trigger()
    np.testing.assert_allclose(ms[ids[0]].pixels[7], before + [1.5, -0.75])
    moved = ms[ids[0]].pixels[7].copy()
    n_edits = st.undo_stack.count()
    assert not review.move_point(99, 1.0, 1.0)  # the core refuses: no such point
    assert win.messages[-1][0] == "error" and "no point 99" in win.messages[-1][1]
    assert st.undo_stack.count() == n_edits
    # the view shows the moved point, coloured as edited
    np.testing.assert_allclose(review.view.points.xy[7], moved)

    # delete a point, add it back at the same pixel, undo both
    im1 = ms[ids[1]]
    review.show_image(ids[1])
    px, pid = im1.pixels[10].copy(), int(im1.point_ids[10])
    review.view.select_point(10)
    assert review.delete_selected()
    assert len(ms[ids[1]]) == 47 and pid not in ms[ids[1]].point_ids
    assert pid in review.presenter.missing_ids()
    assert review.presenter.add_point(px[0], px[1], pid)
    assert len(ms[ids[1]]) == 48 and pid in ms[ids[1]].point_ids
    win.act_undo.trigger()
    win.act_undo.trigger()
    assert len(ms[ids[1]]) == 48
    np.testing.assert_array_equal(ms[ids[1]].pixels[10], px)

    # re-detect one image with other settings (background), undoable
    job = review.presenter.redetect({"fallbacks": False, "rectify": False, "mirrored": False})
    wait_idle(qtbot, win)
    assert job.state == "done" and ms[ids[1]].detection == "ok" and len(ms[ids[1]]) == 48
    assert win.act_undo.text().startswith("&Undo") or win.state.undo_stack.canUndo()
    win.act_undo.trigger()  # back to the first detection
    np.testing.assert_array_equal(ms[ids[1]].pixels[10], px)

    # keyboard: next image, then reject (R) the last one
    review.show_image(ids[0])
    review.setFocus()
    qtbot.keyClick(review, Qt.Key.Key_N)
    assert review.presenter.current == ids[1]
    review.show_image(ids[-1])
    review.thumbs.setFocus()
    qtbot.keyClick(review.thumbs, Qt.Key.Key_R)
    assert ms[ids[-1]].status == REJECTED
    assert review.thumbs.items[ids[-1]].status == "rejected"
    assert len(ms.accepted()) == N_IMAGES - 1

    # pose chaining: generic central calibration, stepped through
    chain = win.page["chaining"]
    win.go_to("chaining")
    assert chain.showing_content()
    chain.run()
    wait_idle(qtbot, win)
    cal = st.calibrations["generic-central"]
    assert ids[-1] not in cal.image_ids and len(cal.image_ids) >= 3
    assert cal.rms_px() < 1.0
    assert len(cal.steps) >= 2 and cal.steps[0].action == "init"
    chain.set_step(0)
    first = cal.steps[0]
    # the bars are the step's grids, in the grid table's order
    assert chain.bars.labels == [g.rsplit(".", 1)[0]
                                 for g in chain.presenter.table_order(first.grids_in)]
    chain.next_btn.click()
    assert chain.presenter.step_index == 1 and chain.presenter.current_step() is cal.steps[1]
    quiet = [k for k, s in enumerate(cal.steps) if not s.rms_per_grid and k > 0][:1]
    for k in quiet:  # a step without figures shows the latest ones before it
        chain.set_step(k)
        assert np.isfinite(chain.bars.values).sum() >= 3
    chain.set_step(1)
    assert chain.view3d.mode == "still" and chain.view3d.last_image is not None
    assert chain.view3d.last_image.std() > 5  # something was drawn
    assert chain.overlap.matrix.shape == (len(cal.info["overlap_ids"]),) * 2
    assert chain.warnings.count() >= 1

    # the review now colours points by their residual under this calibration
    win.go_to("review")
    review.show_image(ids[0])
    review.color_by.setCurrentIndex(review.color_by.findData("residual"))
    res = review.presenter.residuals(ids[0])
    assert res is not None and np.isfinite(res).sum() > 20
    assert len({tuple(c) for c in review.view.points.rgb}) > 3  # a ramp, not 2 statuses
    # an edit after calibrating marks the calibration as out of date
    assert not st.is_stale("generic-central")
    u, v = ms[ids[2]].pixels[0]
    review.show_image(ids[2])
    assert review.move_point(0, u + 0.5, v)
    assert st.is_stale("generic-central")
    win.go_to("chaining")
    assert "changed since" in chain.summary.text()
    win.go_to("review")
    win.act_undo.trigger()

    # model comparison: fit the pinhole model (no cross-validation, for time), choose it
    cmp_page = win.page["comparison"]
    win.go_to("comparison")
    cmp_page.set_models(("pinhole",), cv=False)
    cmp_page.run()
    wait_idle(qtbot, win)
    assert st.comparison is not None and [r["model"] for r in st.comparison.rows] == ["pinhole"]
    assert set(cmp_page.table.names) == {"pinhole", "generic-central"}
    cmp_page.table.select_name("pinhole")
    assert len(cmp_page.field.lines) > 2  # the residual arrows, their heads and the scale bar
    cmp_page.choose(cmp_page.table.selected_name())
    assert st.chosen == "pinhole"
    rms_pinhole = st.calibrations["pinhole"].rms_px()
    assert rms_pinhole < 1.5

    # perspective view: render, move a slider, render again
    persp = win.page["perspective"]
    win.go_to("perspective")
    assert persp.showing_content()
    qtbot.waitUntil(persp.presenter.up_to_date, timeout=60_000)
    first_view = persp.presenter.last_result[0].copy()
    persp.sliders["yaw"].setValue(25)
    qtbot.waitUntil(lambda: persp.presenter.up_to_date() and persp.presenter.shown_request[3] == 25.0, timeout=60_000)
    second_view = persp.presenter.last_result[0]
    assert first_view.shape == second_view.shape == (480, 640, 3)
    assert np.abs(first_view.astype(int) - second_view.astype(int)).mean() > 3
    assert np.isfinite(persp.presenter.last_result[1]).any()  # footprint drawn on the source

    # export rays (NPZ + CSV), the model (JSON + YAML) and undistorted images
    exp = win.page["export"]
    win.go_to("export")
    out = tmp_path / "export"
    exp.folder.setText(str(out))
    exp.csv.setChecked(True)
    exp.yaml.setChecked(True)
    exp.export()
    wait_idle(qtbot, win)
    assert all(line.startswith("wrote") for line in exp.last_log), exp.last_log
    z = np.load(out / "rays.npz")
    assert str(z["kind"]) == "central" and z["pixels"].shape[1] == 2
    np.testing.assert_allclose(np.linalg.norm(z["directions"], axis=1), 1.0, atol=1e-9)
    csv = np.loadtxt(out / "rays.csv", delimiter=",", skiprows=1)
    assert csv.shape == (len(z["pixels"]), 8)
    model = json.loads((out / "model.json").read_text())
    assert model["model"] == "pinhole"
    assert "camera_matrix" in (out / "model.yaml").read_text()
    pngs = sorted((out / "undistorted").glob("*.png"))
    assert len(pngs) == N_IMAGES

    # save, close, reopen
    persp_angles = persp.angles()
    session = tmp_path / "demo.raycal"
    assert win.save_to(str(session))
    assert not st.dirty and "*" not in win.windowTitle().replace("[*]", "")
    assert (session / "session.json").is_file()
    win.close()

    win2 = make_window()
    assert win2.open_session(str(session))
    st2 = win2.state
    assert st2.matches.ids() == ids
    np.testing.assert_array_equal(st2.matches[ids[0]].pixels[7], moved)
    assert st2.matches[ids[0]].point_status[7] == EDITED
    assert st2.matches[ids[-1]].status == REJECTED
    assert set(st2.calibrations) == {"generic-central", "pinhole"}
    assert st2.chosen == "pinhole"
    assert st2.calibrations["pinhole"].rms_px() == pytest.approx(rms_pinhole, rel=1e-12)
    assert st2.comparison is not None and st2.comparison.rows[0]["model"] == "pinhole"
    assert win2.current_step() == "export"
    assert win2.page["perspective"].angles() == persp_angles
    chain2 = win2.page["chaining"]
    assert chain2.presenter.calibration() is not None and chain2.steps.count() == len(cal.steps)
    assert not st2.dirty
