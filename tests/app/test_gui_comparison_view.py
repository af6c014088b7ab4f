"""Comparison page: the histogram's axis reads in px (no SI rescaling), and the residual
vector field draws one chosen image's residuals, with arrowheads and a scale bar."""
from __future__ import annotations

import cv2
import numpy as np
import pyqtgraph as pg
import pytest

pytest.importorskip("pytestqt")


@pytest.fixture
def compared(qtbot, win, sim_matches, tmp_path):
    ms, _ = sim_matches
    ms = ms.copy()
    for k, im in enumerate(ms.images.values()):
        p = tmp_path / f"v{k}.png"
        cv2.imwrite(str(p), np.full((480, 640, 3), 90, np.uint8))
        im.path = str(p)
    win.state.set_matches(ms)
    win.go_to("comparison")
    page = win.page["comparison"]
    page.set_models(("pinhole",), cv=False)
    with qtbot.waitSignal(page.presenter.control.finished, timeout=120_000):
        assert page.run() is not None
    page.table.select_name("pinhole")
    qtbot.waitUntil(lambda: page.selected == "pinhole", timeout=5000)
    yield win, page
    win.runner.cancel_all()
    win.runner.wait(30_000)


def test_histogram_axis_is_in_px_without_si_rescaling(qtbot, compared):
    _win, page = compared
    qtbot.wait(50)
    ax = page.hist.getAxis("bottom")
    lo, hi = page.hist.getViewBox().viewRange()[0]
    assert hi < 5  # 0.1 px noise: the axis spans a fraction of a pixel, in px
    assert "x0.001" not in ax.labelString() and ax.autoSIPrefixScale == 1.0
    assert "residual (px)" in ax.labelString()


def test_residual_field_shows_one_chosen_image_with_heads_and_scale_bar(qtbot, compared):
    win, page = compared
    ms = win.state.matches
    assert [page.field_image.itemData(i) for i in range(page.field_image.count())] == ms.ids()
    page.field_image.setCurrentIndex(2)
    iid = ms.ids()[2]
    curves = [it for it in page.field.lines if isinstance(it, pg.PlotCurveItem)]
    shafts, heads = curves[0], curves[1]
    n = len(ms[iid])
    assert len(shafts.xData) == 2 * n  # one segment per observation of that image only
    assert len(heads.xData) == 4 * n  # two barbs per arrow
    texts = [it for it in page.field.lines if isinstance(it, pg.TextItem)]
    assert len(texts) == 1 and "px residual" in texts[0].toPlainText()
    assert iid in page.field_title.text()
    # the bar's drawn length is its label's residual length times the arrow scale
    bar = curves[2]
    value = float(texts[0].toPlainText().split()[0])
    assert abs((bar.xData[1] - bar.xData[0]) - value * page.scale.value()) < 1e-6 * page.scale.value()


def test_the_smooth_models_knot_curve_is_shown_only_for_it(qtbot, compared):
    import dataclasses

    from core.calib.record import SplineRecord

    win, page = compared
    assert page.knots.isHidden()                        # pinhole: no knots to choose
    cal = win.state.calibrations["pinhole"]
    curve = {4: 0.52, 7: 0.431, 10: 0.428, 13: 0.45}
    record = SplineRecord("fisheye", 0.5, (10, 8), curve, 1e-3, 200, 900)
    win.state.set_calibration("spline-central", dataclasses.replace(cal, record=record))
    page.table.select_name("spline-central")
    qtbot.waitUntil(lambda: page.selected == "spline-central", timeout=5000)
    assert not page.knots.isHidden()
    assert "10 × 8 control points" in page.knots.plotItem.titleLabel.text
    line = page.knots.plotItem.listDataItems()[0]
    np.testing.assert_array_equal(line.xData, [4, 7, 10, 13])
    np.testing.assert_allclose(line.yData, [0.52, 0.431, 0.428, 0.45])
    marks = [it for it in page.knots.plotItem.items if isinstance(it, pg.InfiniteLine)]
    assert [m.value() for m in marks] == [10]
    page.table.select_name("pinhole")
    qtbot.waitUntil(lambda: page.selected == "pinhole", timeout=5000)
    assert page.knots.isHidden()
