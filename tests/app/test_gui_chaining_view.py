"""Pose-chaining page: an empty state before a run, the RMS figures labelled, the plots in
the grid table's order and readable with many (24) grids."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")


@pytest.fixture(scope="module")
def many_grids():
    """24 views of an 8x6 chessboard by a simulated fisheye (0.1 px noise)."""
    from core.sim import make_camera, observe_sparse, planar_grid, random_poses

    cam = make_camera("fisheye", image_size=(800, 600), seed=3)
    ids, pts = planar_grid(8, 6, 25.0)
    R, t = random_poses(cam, pts, 24, seed=4)
    return observe_sparse(cam, ids, pts, R, t, noise_px=0.1, seed=5,
                          target="chessboard:8x6:25mm").matches


@pytest.fixture
def chain(qtbot, win, many_grids):
    win.state.set_matches(many_grids.copy())
    win.go_to("chaining")
    page = win.page["chaining"]
    yield win, page
    win.runner.cancel_all()
    win.runner.wait(30_000)


def test_before_a_run_the_plots_say_so(chain):
    _win, page = chain
    assert page.showing_content()
    assert "Calibrate" in page.bars.message and not page.bars.getPlotItem().getAxis("left").isVisible()
    assert page.spectrum.message and page.overlap.message


def test_24_grids_labelled_by_row_number_without_crowding(qtbot, chain):
    win, page = chain
    p, ids = page.presenter, win.state.matches.ids()
    labels = p.grid_labels()
    assert [labels[i] for i in ids] == [str(k + 1) for k in range(24)]
    assert p.table_order(ids[::-1]) == ids
    page.bars.set_bars([labels[i] for i in ids], np.linspace(0.1, 0.3, 24))
    ticks = page.bars.getAxis("bottom")._tickLevels[0]
    assert 2 <= len(ticks) <= max(2, page.bars.width() // 70)
    page.overlap.set_matrix(np.ones((24, 24)), [labels[i] for i in ids], mark=3)
    left = page.overlap.plot.getAxis("left")._tickLevels[0]
    assert all(text.strip().isdigit() for _pos, text in left)  # numbers, no names
    assert 2 <= len(left) <= max(2, page.overlap.height() // 22)
    bottom = page.overlap.plot.getAxis("bottom")._tickLevels[0]
    assert 2 <= len(bottom) <= max(2, page.overlap.width() // 34)
    # a message, then values: the plot ranges over the values again, not the message's 0…1
    page.spectrum.show_message("after a calibration")
    page.spectrum.set_values([1.0, 0.1, 1e-3])
    qtbot.wait(20)
    (_x0, _x1), (y0, y1) = page.spectrum.getViewBox().viewRange()
    assert y0 < -2.5 and y1 >= 0


@pytest.fixture
def calibrated(qtbot, win):
    from core.sim.scenes import dense_scene

    ms, _ = dense_scene("pinhole", K=6, seed=0, noise_px=0.1)
    win.state.set_matches(ms)
    win.go_to("chaining")
    page = win.page["chaining"]
    with qtbot.waitSignal(page.presenter.control.finished, timeout=240_000):
        assert page.run() is not None
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=10_000)
    yield win, page
    win.runner.cancel_all()
    win.runner.wait(30_000)


def test_after_a_run_bars_in_table_order_and_rms_named(calibrated):
    win, page = calibrated
    cal = page.presenter.calibration()
    assert cal is not None and not page.bars.message and not page.overlap.message
    assert not page.spectrum.message
    ids = win.state.matches.ids()
    names = page.presenter.grid_labels()
    shown = [i for i in ids if names[i] in page.bars.labels]
    assert page.bars.labels == [names[i] for i in shown]  # the table's order
    # the two RMS figures say what they are
    assert "final reprojection RMS" in page.summary.text() and "first-order" in page.summary.text()
    assert any("bundle ≈" in page.steps.item(i).text() for i in range(page.steps.count()))
    # a good fit carries no "fit the central model poorly" warning
    assert cal.rms_px() < 1.0
    assert not any("model poorly" in w for w in cal.warnings)
