"""Residual colours, the model table's recommended mark, bars and the look-around view."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QPointF, Qt  # noqa: E402

from core.matches import AUTO, EDITED, REJECTED  # noqa: E402
from widgets.colors import FAILED_RGB, STATUS_RGB, residual_rgb, status_rgb  # noqa: E402
from widgets.look_view import LookView  # noqa: E402
from widgets.model_table import ModelTable  # noqa: E402
from widgets.plots import BarPlot  # noqa: E402


def test_residual_colours_ramp_from_blue_to_red_and_grey_for_nan():
    rgb = residual_rgb(np.array([0.0, 0.5, 1.0, 5.0, np.nan]), vmax=1.0)
    assert tuple(rgb[0]) == (68, 1, 84)
    assert tuple(rgb[2]) == tuple(rgb[3]) == (240, 60, 40)  # at and beyond vmax
    assert tuple(rgb[4]) == FAILED_RGB
    assert rgb[1, 1] > rgb[0, 1]  # brighter in the middle


def test_status_colours():
    rgb = status_rgb(np.array([AUTO, EDITED, REJECTED]))
    assert [tuple(c) for c in rgb] == [STATUS_RGB[AUTO], STATUS_RGB[EDITED], STATUS_RGB[REJECTED]]


ROWS = [{"model": "pinhole", "kind": "central", "rms_px": 0.6, "median_px": 0.5, "p95_px": 1.1,
         "cv_rms_px": 0.77, "n_params": 69, "time_s": 4.4},
        {"model": "fisheye", "kind": "central", "rms_px": 0.52, "median_px": 0.4, "p95_px": 0.9,
         "cv_rms_px": 0.68, "n_params": 68, "time_s": 11.8},
        {"model": "generic-central", "kind": "central", "rms_px": 0.2, "median_px": float("nan"),
         "p95_px": 0.4, "cv_rms_px": None, "n_params": None, "time_s": 8.0}]


def test_model_table_marks_the_recommended_and_chosen_models(qtbot):
    t = ModelTable()
    qtbot.addWidget(t)
    picked = []
    t.model_selected.connect(picked.append)
    t.set_rows(ROWS, recommended="fisheye", chosen="pinhole")
    assert t.rowCount() == 3
    assert "★ recommended" in t.item(1, 0).text() and t.item(1, 0).font().bold()
    assert "in use" in t.item(0, 0).text() and "★" not in t.item(0, 0).text()
    assert t.item(2, 3).text() == "–" and t.item(2, 5).text() == "–"  # NaN / None
    assert t.item(0, 2).text() == "0.600"
    assert t.selected_name() == "pinhole"  # the chosen one is selected first
    t.select_name("generic-central")
    assert picked[-1] == "generic-central"


def test_bar_plot_keeps_labels_and_values():
    bars = BarPlot("t")
    bars.set_bars(["a", "b", "c"], [0.1, np.nan, 0.3], highlight={2})
    assert bars.labels == ["a", "b", "c"]
    np.testing.assert_array_equal(np.isnan(bars.values), [False, True, False])


def test_look_view_reports_drags_as_fractions_of_the_view(qtbot):
    v = LookView()
    qtbot.addWidget(v)
    v.resize(400, 300)
    v.show()
    qtbot.waitExposed(v)
    v.set_image(np.zeros((300, 400, 3), np.uint8))
    got = []
    v.dragged.connect(lambda dx, dy: got.append((dx, dy)))
    qtbot.mousePress(v, Qt.MouseButton.LeftButton, pos=QPointF(100, 100).toPoint())
    qtbot.mouseMove(v, QPointF(140, 70).toPoint())
    qtbot.mouseRelease(v, Qt.MouseButton.LeftButton, pos=QPointF(140, 70).toPoint())
    dx = sum(g[0] for g in got)
    dy = sum(g[1] for g in got)
    assert dx == pytest.approx(40 / 400, abs=1e-6) and dy == pytest.approx(-30 / 300, abs=1e-6)
