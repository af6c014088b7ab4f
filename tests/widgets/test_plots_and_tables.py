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


def test_model_table_has_one_cv_figure_with_coverage_failed_folds_and_warnings(qtbot):
    """The protocol's CV RMS is the one CV column; coverage and failed folds beside it;
    the capped common-observation figure only in the CV cell's tooltip, named as such;
    an ineligible or overfitting model is marked."""
    from widgets.model_table import COLUMNS

    rows = [dict(ROWS[0], cv_coverage=0.95, cv_failed_folds=0, cv_penalty_px=2.5,
                 cv_common_capped_rms_px=0.41, warnings=[]),
            dict(ROWS[1], cv_coverage=1.0, cv_failed_folds=0, cv_penalty_px=2.0,
                 warnings=["overfits: more data or a coarser model (…)"])]
    t = ModelTable()
    qtbot.addWidget(t)
    t.set_rows(rows, recommended="fisheye", chosen="fisheye")
    keys = [k for k, _ in COLUMNS]
    cv_cols = [k for k in keys if k.startswith("cv_") and k.endswith("_px")]
    assert cv_cols == ["cv_rms_px"]
    j = keys.index("cv_rms_px")
    assert keys[j + 1:j + 3] == ["cv_coverage", "cv_failed_folds"]
    assert t.item(0, j + 1).text() == "95.0 %" and t.item(0, j + 2).text() == "0"
    tip = t.item(0, j).toolTip()
    assert "0.410" in tip and "capped" in tip and "not used alone" in tip and "2.500" in tip
    assert "not eligible" in t.item(0, 0).text() and "95.0 %" in t.item(0, 0).toolTip()
    assert "overfits" in t.item(1, 0).text() and "not eligible" not in t.item(1, 0).text()
