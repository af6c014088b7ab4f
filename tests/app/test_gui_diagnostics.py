"""Calibration diagnostics (issue #14, new views): the numbers each view shows are the
core's figures, a bar click opens its image in Review, the threshold rejection is one
undoable edit, and the maps match core.calib.imagemaps / uncertainty."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import Qt  # noqa: E402

from core.calib import Calibration  # noqa: E402
from core.calib.imagemaps import binned_residuals, coverage, projection_difference  # noqa: E402
from core.calib.intrinsics import parameter_table, per_image_rms  # noqa: E402
from core.calib.parametric import calibrate_parametric  # noqa: E402
from core.calib.uncertainty import projection_uncertainty  # noqa: E402
from core.matches import REJECTED, ImageMatches, MatchSet  # noqa: E402
from core.models import GenericModel  # noqa: E402
from widgets.parameter_table import fmt  # noqa: E402

BAD = "grid03"


@pytest.fixture(scope="module")
def data(sim_matches):
    """The simulated set with image BAD shaken by 2 px noise; its pinhole and fisheye fits."""
    ms, cam = sim_matches
    ms = ms.copy()
    ms[BAD].pixels[:] += np.random.default_rng(7).normal(0, 2.0, ms[BAD].pixels.shape)
    cals = {n: calibrate_parametric(ms, n) for n in ("pinhole", "fisheye")}
    return ms, cam, cals


@pytest.fixture
def page(win, data):
    ms, _cam, cals = data
    win.state.set_matches(ms.copy())
    for n, c in cals.items():
        win.state.set_calibration(n, c)
    win.go_to("diagnostics")
    p = win.page["diagnostics"]
    assert p.showing_content()
    return p


def test_intrinsics_show_the_parameters_and_their_standard_errors(page, data):
    cal = data[2]["pinhole"]
    assert page.presenter.calibration()[0] == "pinhole"           # the model in use
    rows = parameter_table(cal)
    assert page.params.rowCount() == len(rows) == 9
    for k, r in enumerate(rows):
        assert page.params.cell_text(k, 0) == r.name
        assert float(page.params.cell_text(k, 1)) == pytest.approx(r.value, rel=1e-5, abs=1e-9)
        assert page.params.cell_text(k, 2) == f"± {fmt(r.std)}" and np.isfinite(r.std) and r.std > 0
    assert page.params.cell_text(0, 3) == "px" and page.params.cell_text(4, 3) == ""
    assert f"RMS {cal.rms_px():.3f} px" in page.summary.text()
    page.model.setCurrentIndex(page.model.findData("fisheye"))
    assert page.params.cell_text(4, 0) == "k1" and page.params.rowCount() == 8


def test_a_generic_model_gets_its_summary(page, data):
    ms, cam, _ = data
    uu, vv = np.meshgrid(np.arange(4, 640, 8.0), np.arange(4, 480, 8.0))
    pix = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = cam.unproject(pix)
    g = GenericModel(pix, o, d, cam.image_size, kind="central", center=np.zeros(3))
    cal = Calibration(g, "camera", (), np.zeros((0, 3, 3)), np.zeros((0, 3)), {}, {}, {})
    page.ctx.state.set_calibration("generic-central", cal)
    page.model.setCurrentIndex(page.model.findData("generic-central"))
    text = page.summary.text()
    assert f"{len(pix)} calibrated rays" in text and "centre (0, 0, 0)" in text
    assert "calibrated area 100.0 %" in text
    cells = {page.params.cell_text(k, 0): page.params.cell_text(k, 1) for k in range(page.params.rowCount())}
    assert cells["kind"] == "central" and int(cells["calibrated rays"]) == len(pix)
    assert float(cells["centre x"]) == 0 and float(cells["calibrated area"]) == pytest.approx(100)
    assert page.params.cell_text(0, 2) == "—"


def test_the_error_chart_shows_the_per_image_rms_and_a_click_opens_review(page, data, win, qtbot):
    rms = per_image_rms(data[2]["pinhole"])
    assert page.chart.ids == list(rms)
    assert np.allclose(page.chart.values, list(rms.values()))
    page.tabs.setCurrentIndex(1)
    qtbot.wait(50)
    pos = page.chart.bar_position(BAD)
    qtbot.mouseClick(page.chart.viewport(), Qt.MouseButton.LeftButton, pos=pos)
    qtbot.waitUntil(lambda: win.current_step() == "review", timeout=3_000)
    assert win.page["review"].presenter.current == BAD


def test_threshold_rejection_is_one_undoable_edit(page, data, win):
    rms = per_image_rms(data[2]["pinhole"])
    second = sorted(rms.values())[-2]
    page.threshold.setValue((second + rms[BAD]) / 2)
    assert page.chart.above() == [BAD]
    st = win.state
    page.reject_btn.click()
    assert st.matches[BAD].status == REJECTED
    assert sum(im.status == REJECTED for im in st.matches.images.values()) == 1
    assert page.chart.excluded == {BAD}                             # drawn grey
    st.undo_stack.undo()
    assert st.matches[BAD].status != REJECTED and page.chart.excluded == set()
    st.undo_stack.redo()
    assert st.matches[BAD].status == REJECTED
    page.threshold.setValue(0.0)
    page.reject_btn.click()                                          # every other image
    assert all(im.status == REJECTED for im in st.matches.images.values())
    st.undo_stack.undo()                                             # one step restores them all
    assert [i for i, im in st.matches.images.items() if im.status == REJECTED] == [BAD]


def test_residual_map_is_the_core_binned_mean(page, data):
    ms, _cam, cals = data
    cal = cals["pinhole"]
    page.res_cell.setValue(80)
    P = np.vstack([ms[i].pixels[cal.used[i] & ~cal.outliers[i]] for i in cal.residuals_px])
    R = np.vstack([cal.residuals_px[i][cal.used[i] & ~cal.outliers[i]] for i in cal.residuals_px])
    want = binned_residuals(P, R, ms.image_size, 80).magnitude()
    got = page.resmap.values
    assert got.shape == want.shape and np.array_equal(np.isnan(got), np.isnan(want))
    assert np.allclose(got[np.isfinite(got)], want[np.isfinite(want)])
    assert page.resmap.unit == "mean residual (px)" and len(page.resmap.overlays) > 3


def test_coverage_counts_the_detections_and_warns_about_empty_corners(page, data):
    ms = page.ctx.state.matches
    pix = np.vstack([im.pixels[im.active_mask] for im in ms.accepted()])
    want = coverage(pix, ms.image_size, page.cov_cell.value())
    got = page.covmap.values
    assert np.allclose(np.nan_to_num(got), want.counts)
    assert page.covmap.note.isHidden() == (want.warning is None)
    # the same views with the detections near the image border removed
    w, h = ms.image_size
    centre = MatchSet(ms.target, ms.image_size)
    for im in ms.images.values():
        keep = (np.abs(im.pixels[:, 0] - w / 2) < 0.3 * w) & (np.abs(im.pixels[:, 1] - h / 2) < 0.3 * h)
        if keep.sum() >= 12:
            centre.add_image(ImageMatches.new(im.image_id, im.pixels[keep], im.point_ids[keep],
                                              im.points[keep]))
    page.ctx.state.set_matches(centre)
    page.ctx.state.set_calibration("pinhole", calibrate_parametric(centre, "pinhole"))
    assert not page.covmap.note.isHidden()
    assert "no observations near the corners: top-left, top-right" in page.covmap.note.text()


def test_uncertainty_and_difference_maps_are_computed_in_the_background(page, data, qtbot):
    cals = data[2]
    page.other.setCurrentIndex(page.other.findData("fisheye"))
    with qtbot.waitSignal(page.presenter.control.finished, timeout=60_000):
        page.compute_maps()
    u = projection_uncertainty(cals["pinhole"].model, cals["pinhole"].record.covariance, step=16)
    got = page.uncmap.values
    assert np.allclose(got[np.isfinite(got)], u.std_px[np.isfinite(u.std_px)])
    d = projection_difference(cals["pinhole"].model, cals["fisheye"].model, step=16)
    got = page.diffmap.values
    assert np.allclose(got[np.isfinite(got)], d.diff_px[np.isfinite(d.diff_px)], atol=1e-6)
    assert page.uncmap.note.isHidden() and page.diffmap.note.isHidden()


def test_3d_view_frustum_centring_and_click_a_board(page, data, win, qtbot):
    ms, _cam, cals = data
    cal = cals["pinhole"]
    page.tabs.setCurrentIndex(page.tabs.count() - 1)
    qtbot.wait(50)
    sc = page.view3d.scene
    assert page.grid_ids == list(cal.image_ids) and len(sc.grids) == len(cal.image_ids)
    o, e, forward = sc.frustum
    assert np.allclose(o, 0) and len(o) >= 4                     # the pinhole's centre
    w, h = ms.image_size
    assert np.allclose(cal.model.project(forward[1:]), [[(w - 1) / 2, (h - 1) / 2]], atol=1e-6)
    q = cal.model.project(e)
    assert np.isfinite(q).all() and np.abs(np.minimum(q, np.subtract(ms.image_size, 1) - q).min(axis=1)).max() < 9
    R, t = cal.pose(page.grid_ids[2])
    assert np.allclose(sc.grids[2], ms[page.grid_ids[2]].points @ R.T + t)   # camera frame
    page.centred.setCurrentIndex(page.centred.findData("board"))
    sc = page.view3d.scene
    assert np.allclose(sc.grids[0], ms[page.grid_ids[0]].points, atol=1e-9)  # board frame
    R0, t0 = cal.pose(page.grid_ids[0])
    assert np.allclose(sc.center, -R0.T @ t0)                     # the camera seen from board 0
    px = page.view3d.grid_px
    gap = np.array([np.min(np.delete(np.linalg.norm(px - px[k], axis=1), k)) for k in range(len(px))])
    k = int(np.argmax(gap))
    assert gap[k] > 10
    qtbot.mouseClick(page.view3d.still, Qt.MouseButton.LeftButton, pos=page.view3d.still_position(k))
    qtbot.waitUntil(lambda: win.current_step() == "review", timeout=3_000)
    assert win.page["review"].presenter.current == page.grid_ids[k]


def test_coverage_in_images_and_review_follows_the_edits(page, win, data):
    st = win.state

    def want():
        pix = np.vstack([im.pixels[im.active_mask] for im in st.matches.accepted()])
        return coverage(pix, st.matches.image_size, 40).counts

    images, review = win.page["images"], win.page["review"]
    win.go_to("images")
    images.left.setCurrentWidget(images.coverage)
    assert np.allclose(np.nan_to_num(images.coverage.map.values), want())
    assert "the calibrated area (100 % of the image)" in images.coverage.map.plot.titleLabel.text
    win.go_to("review")
    review.center.setCurrentWidget(review.coverage)
    before = np.nan_to_num(review.coverage.map.values).sum()
    review.show_image(BAD)
    review.reject_image()
    after = np.nan_to_num(review.coverage.map.values)
    assert np.allclose(after, want()) and after.sum() == before - len(st.matches[BAD])


def test_spline_uncertainty_map_and_the_ray_table_note(page, data, qtbot):
    """spline-central gets the bundle covariance's map (core.calib.bundle_uncertainty) at
    the boards' median distance; a per-pixel ray table a note saying why it has none."""
    from app.steps.diagnostics.presenter import NO_COVARIANCE_TABLE, uncertainty_job
    from core.calib.spline import calibrate_spline

    ms, cam, _ = data
    cal = calibrate_spline(ms, knots=6, smoothness=0.1, starts=("pinhole",))
    page.ctx.state.set_calibration("spline-central", cal)
    page.model.setCurrentIndex(page.model.findData("spline-central"))
    with qtbot.waitSignal(page.presenter.control.finished, timeout=60_000):
        page.compute_maps()
    want = uncertainty_job(cal, ms)()["uncertainty"].std_px
    got = page.uncmap.values
    assert np.isfinite(want).mean() > 0.9 and np.array_equal(np.isnan(got), np.isnan(want))
    assert np.allclose(got[np.isfinite(got)], want[np.isfinite(want)])
    assert "fixed to the boards" in page.uncmap.plot.titleLabel.text and page.uncmap.note.isHidden()
    page.tabs.setCurrentIndex(0)
    cells = {page.params.cell_text(k, 0): page.params.cell_text(k, 1) for k in range(page.params.rowCount())}
    assert cells["start (base) model"] == "pinhole" and int(cells["knots across x"]) == 6
    assert float(cells["base fx"]) == pytest.approx(cal.model.base.fx, rel=1e-5)
    assert "6×" in page.summary.text() and "B-spline correction" in page.summary.text()
    uu, vv = np.meshgrid(np.arange(4, 640, 8.0), np.arange(4, 480, 8.0))
    pix = np.column_stack([uu.ravel(), vv.ravel()])
    g = GenericModel(pix, *cam.unproject(pix), cam.image_size, kind="central", center=np.zeros(3))
    page.ctx.state.set_calibration("generic-central", Calibration(
        g, "camera", (), np.zeros((0, 3, 3)), np.zeros((0, 3)), {}, {}, {}))
    page.model.setCurrentIndex(page.model.findData("generic-central"))
    with qtbot.waitSignal(page.presenter.control.finished, timeout=60_000):
        page.compute_maps()
    assert not page.uncmap.note.isHidden() and page.uncmap.note.text() == NO_COVARIANCE_TABLE


def test_3d_view_double_click_a_board_in_the_interactive_view(page, win, qtbot):
    """The interactive (OpenGL) mode: a left double click's VTK events on a board, picked
    by pyvista and handed to the view's callback, open that board's image in Review; a
    single press (the start of a rotation) does not. An off-screen plotter stands in for
    the GL window (the test has no display); the clicks go through VTK's own events and
    picker."""
    pv = pytest.importorskip("pyvista")
    from widgets.view3d import display_points

    view = page.view3d
    plotter = pv.Plotter(off_screen=True, window_size=[720, 480])
    view.plotter = plotter
    plotter.track_click_position(view._picked, side="left", double=True)
    iren = plotter.iren.interactor

    def click(x, y):
        iren.SetEventInformation(int(round(x)), int(round(plotter.window_size[1] - y)))
        iren.InvokeEvent("LeftButtonPressEvent")
        iren.InvokeEvent("LeftButtonReleaseEvent")

    try:
        page.tabs.setCurrentIndex(page.tabs.count() - 1)
        page._draw_3d()
        centres = display_points(plotter, view.scene.grid_centres())
        gap = [np.min(np.delete(np.linalg.norm(centres - centres[k], axis=1), k))
               for k in range(len(centres))]
        for k in np.argsort(gap)[::-1][:2]:                 # the two most isolated boards
            assert gap[k] > 2 * view.PICK_PX / 3
            win.go_to("diagnostics")
            plotter.iren._click_time = 0                     # the next press is a single one
            click(*centres[k])
            qtbot.wait(50)
            assert win.current_step() == "diagnostics"
            click(*centres[k])
            qtbot.waitUntil(lambda: win.current_step() == "review", timeout=3_000)
            assert win.page["review"].presenter.current == page.grid_ids[k]
    finally:
        view.close_view()
