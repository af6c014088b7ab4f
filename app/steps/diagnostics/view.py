"""Step 5 — Calibration diagnostics: what a calibration engineer checks before trusting a
model — its parameters with standard errors (or a generic model's summary), the
per-image error chart (click a bar: the image in Review; reject the images over a
threshold, undoable), the binned residual map, the detections' coverage with the
empty-corner warning, the projection uncertainty and difference maps, and the 3D view
(frustum, camera- or board-centred; click a board to open its image). The state
and the calls are the :class:`DiagnosticsPresenter`'s; this page draws them."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QComboBox, QDoubleSpinBox, QLabel, QPushButton, QSplitter,
                               QTabWidget, QVBoxLayout)

from app.steps.base import StepPage, column, fill, row
from app.steps.comparison.view import nice_length
from app.steps.coverage_view import CoveragePanel
from app.steps.diagnostics.presenter import DiagnosticsPresenter
from widgets.error_chart import ErrorChart
from widgets.image_map import ImageMap
from widgets.parameter_table import ParameterTable
from widgets.run_control import RunControl
from widgets.view3d import RayPoseView, Scene

UNC_TOP = 4
#: the residual map's arrows: cyan stands out on every colour of "inferno" (white
#: vanished on its bright, most biased cells)
ARROW_RGB = (60, 230, 255)
#: a projection difference below this is rounding (far below any corner's precision)
SAME_PX = 1e-6
MAPS_HINT = ("Left: the RMS displacement √trace Σ of where the model projects the ray of each "
             "pixel under the observation noise (mrcal's show-projection-uncertainty): a "
             "parametric model's from its parameter covariance, poses marginalised; "
             "spline-central's from its whole bundle and its parametric start, the point at "
             "the boards' distance fixed to the boards (mrcal's method); the legend tops at "
             f"{UNC_TOP}× the median. Right: how far the other model projects the same "
             "ray, after the rotation (or reflection) that best aligns the two models' frames, "
             "rays compared at infinity (mrcal's show-projection-diff).")


def spin(lo: float, hi: float, value: float, step: float, decimals: int, suffix: str) -> QDoubleSpinBox:
    s = QDoubleSpinBox()
    s.setRange(lo, hi)
    s.setDecimals(decimals)
    s.setSingleStep(step)
    s.setValue(value)
    s.setSuffix(suffix)
    return s


class DiagnosticsPage(StepPage):
    key = "diagnostics"
    title = "Diagnostics"
    refresh_on_show = True

    def __init__(self, ctx, parent=None):
        super().__init__(ctx, parent)
        self.presenter = p = DiagnosticsPresenter(ctx, self)
        self.model = QComboBox()
        self.model.setMinimumContentsLength(16)
        self.tabs = QTabWidget()
        self.tabs.addTab(self._build_intrinsics(), "Intrinsics")
        self.tabs.addTab(self._build_errors(), "Per-image errors")
        self.tabs.addTab(self._build_residuals(), "Residual map")
        self.tabs.addTab(self._build_coverage(), "Coverage")
        self.tabs.addTab(self._build_maps(), "Uncertainty / difference")
        self.tabs.addTab(self._build_3d(), "3D view")
        self.tabs.currentChanged.connect(lambda _i: self._draw_3d())
        fill(QVBoxLayout(self.content), row(QLabel("model:"), self.model, None), (self.tabs, 1),
             margins=False)
        self.model.currentIndexChanged.connect(lambda: p.set_model(self.model.currentData()))
        p.changed.connect(self.redraw)
        for sig in (ctx.state.reset, ctx.state.calibrations_changed):
            sig.connect(self.refresh)
        ctx.state.chosen_changed.connect(lambda _n: (p.set_model(None), self.refresh()))
        ctx.state.matches_changed.connect(lambda _i: self.redraw())
        self.refresh()

    # --- building --------------------------------------------------------------------------
    def _build_intrinsics(self):
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        self.summary.setAlignment(Qt.AlignmentFlag.AlignTop)
        self.params = ParameterTable()
        return column(self.summary, (self.params, 1), None)[0]

    def _build_errors(self):
        self.chart = ErrorChart()
        self.threshold = spin(0.0, 1000.0, 1.0, 0.05, 3, " px")
        self.reject_btn = QPushButton("Reject the images above")
        self.reject_btn.setToolTip("reject every image whose RMS is over the threshold "
                                   "(one edit: Ctrl+Z restores them)")
        hint = QLabel("click a bar to open its image in Detection review · drag the dashed line "
                      "to set the threshold")
        hint.setObjectName("hint")
        self.chart.bar_clicked.connect(self.presenter.request_image)
        self.chart.threshold_changed.connect(self._threshold_dragged)
        self.threshold.valueChanged.connect(lambda v: self.chart.set_threshold(v))
        self.reject_btn.clicked.connect(lambda: self.presenter.reject_above(self.threshold.value()))
        bar = row(QLabel("threshold"), self.threshold, self.reject_btn, None, hint)
        return column((self.chart, 1), bar)[0]

    def _build_residuals(self):
        self.resmap = ImageMap("mean residual per cell", cmap="inferno")
        self.res_cell = spin(10, 400, 50, 10, 0, " px cells")
        self.res_cell.valueChanged.connect(self.redraw)
        return column(row(QLabel("binned over"), self.res_cell, None), (self.resmap, 1))[0]

    def _build_coverage(self):
        self.coverage = CoveragePanel()
        self.covmap, self.cov_cell = self.coverage.map, self.coverage.cell
        self.cov_cell.valueChanged.connect(self.redraw)
        return self.coverage

    def _build_maps(self):
        self.other = QComboBox()
        self.other.setMinimumContentsLength(16)
        self.run_control = RunControl("Compute maps", fmt="{message}", done_text="done")
        self.run_control.row.insertWidget(0, QLabel("difference with"))
        self.run_control.row.insertWidget(1, self.other)
        self.run_control.bind(self.presenter.control)
        self.run_control.run_clicked.connect(self.compute_maps)
        self.uncmap = ImageMap("projection uncertainty", cmap="plasma")
        self.diffmap = ImageMap("projection difference", cmap="magma")
        split = QSplitter()
        split.addWidget(self.uncmap)
        split.addWidget(self.diffmap)
        hint = QLabel(MAPS_HINT)
        hint.setObjectName("hint")
        hint.setWordWrap(True)
        return column(self.run_control, hint, (split, 1))[0]

    def _build_3d(self):
        self.centred = QComboBox()
        self.centred.addItem("camera-centred (the camera at the origin)", "camera")
        self.centred.addItem("board-centred (the first board at the origin)", "board")
        self.view3d = RayPoseView()
        self.grid_ids: list[str] = []
        hint = QLabel("click a board (double-click in the rotatable view) to open its image in "
                      "Detection review · red: the frustum "
                      "(rays through the edge of the calibrated area)")
        hint.setObjectName("hint")
        self.centred.currentIndexChanged.connect(lambda _i: self._draw_3d())
        self.view3d.grid_clicked.connect(lambda k: self.presenter.request_image(self.grid_ids[k]))
        return column(row(self.centred, None, hint), (self.view3d, 1))[0]

    # --- drawing ---------------------------------------------------------------------------
    def refresh(self) -> None:
        st = self.ctx.state
        if not st.calibrations:
            self.show_empty("Calibrate a model first (Pose chaining or Model comparison); its "
                            "diagnostics are shown here.", "Go to Model comparison",
                            lambda: self.ctx.go_to("comparison"))
            return
        self.show_content()
        names, shown = self.presenter.model_names(), self.presenter.calibration()[0]
        for combo, keep in ((self.model, shown), (self.other, self.other.currentData())):
            combo.blockSignals(True)
            combo.clear()
            for n in names:
                combo.addItem(n + (" (in use)" if n == st.chosen else ""), n)
            combo.setCurrentIndex(max(0, combo.findData(keep)))
            combo.blockSignals(False)
        if self.other.count() > 1 and self.other.currentData() == shown:
            self.other.setCurrentIndex(1 if self.other.currentIndex() == 0 else 0)
        self.redraw()

    def redraw(self) -> None:
        """Draw every tab from the presenter (a hidden page redraws when shown)."""
        if (not self.isVisible() or not self.showing_content()
                or self.presenter.calibration()[1] is None):
            return
        self._draw_intrinsics()
        self._draw_errors()
        self._draw_residuals()
        self._draw_coverage()
        self._draw_maps()
        self._draw_3d()
        self.status_changed.emit()

    def _draw_intrinsics(self) -> None:
        self.summary.setText("<br>".join(self.presenter.summary_lines()))
        rows = self.presenter.parameter_rows()
        self.params.set_rows(rows)
        self.params.setVisible(bool(rows))

    def _draw_errors(self) -> None:
        ids, rms, rejected = self.presenter.per_image()
        self.chart.set_errors(ids, rms, rejected)
        self.threshold.blockSignals(True)
        self.threshold.setValue(self.chart.threshold)
        self.threshold.blockSignals(False)

    def _threshold_dragged(self, px: float) -> None:
        self.threshold.blockSignals(True)
        self.threshold.setValue(px)
        self.threshold.blockSignals(False)

    def _draw_residuals(self) -> None:
        b, name = self.presenter.residual_map(self.res_cell.value())
        m = self.resmap
        m.clear()
        m.set_sensor(self.presenter.calibration()[1].model.image_size)
        mag = b.magnitude()
        m.set_map(mag, b.grid.u_edges, b.grid.v_edges, "mean residual (px)")
        fin = mag[np.isfinite(mag)]
        top = float(np.percentile(fin, 95)) if fin.size else 1.0
        scale = 0.45 * self.res_cell.value() / max(top, 1e-9)
        uc, vc = b.grid.centres()
        uu, vv = np.meshgrid(uc, vc)
        bar = nice_length(top)
        m.add_arrows(np.column_stack([uu.ravel(), vv.ravel()]), b.mean.reshape(-1, 2), scale,
                     f"{bar:g} px mean residual", bar, rgb=ARROW_RGB)
        m.set_title(f"{name}: mean residual vector per {self.res_cell.value():g} px cell "
                    f"(cells with ≥ {b.min_count} observations; projected − observed)")

    def _draw_coverage(self) -> None:
        self.coverage.show_coverage(self.presenter.coverage(self.cov_cell.value()))

    def _draw_maps(self) -> None:
        maps, name = self.presenter.maps, self.presenter.calibration()[0]
        self.uncmap.clear()
        self.diffmap.clear()
        size = self.presenter.calibration()[1].model.image_size
        for m in (self.uncmap, self.diffmap):
            m.set_sensor(size)
        u = maps.get("uncertainty")
        if u is not None:
            med = float(np.nanmedian(u.std_px))
            self.uncmap.set_map(u.std_px, *_edges(u.u, u.v), "σ of the projection (px)",
                                vmax=uncertainty_top(u.std_px))
            self.uncmap.set_title(f"{name}: projection uncertainty, median {med:.3f} px<br>"
                                  f"{maps.get('how', '')}")
        else:
            self.uncmap.set_title(f"{name}: projection uncertainty")
            self.uncmap.set_note(maps.get("note", "press Compute maps"))
        d = maps.get("difference")
        if d is not None:
            top = float(np.nanmax(d.diff_px))
            same = top < SAME_PX
            self.diffmap.set_map(d.diff_px, *_edges(d.u, d.v), "projection difference (px)",
                                 vmax=SAME_PX if same else None)
            self.diffmap.set_title(f"{name} − {maps['other']}: projection difference, median "
                                   f"{np.nanmedian(d.diff_px):.3f} px")
            if same:
                self.diffmap.set_note(f"the two models project alike: the largest difference is "
                                      f"{top:.1g} px (rounding)")
        else:
            self.diffmap.set_title("projection difference")
            self.diffmap.set_note("choose another calibrated model and press Compute maps")

    def _draw_3d(self) -> None:
        """The 3D scene, drawn only while its tab is on show (a render takes a while)."""
        if self.tabs.currentIndex() != self.tabs.count() - 1 or self.presenter.calibration()[1] is None:
            return
        fields, self.grid_ids = self.presenter.scene3d(self.centred.currentData())
        self.view3d.set_scene(Scene(**fields))

    # --- input -----------------------------------------------------------------------------
    def compute_maps(self):
        return self.presenter.compute_maps(self.other.currentData())

    def badge(self) -> str:
        name, cal = self.presenter.calibration()
        return f"{name}" if cal is not None else "no model yet"

    def gui_state(self) -> dict:
        return {"tab": self.tabs.currentIndex(), "threshold": self.threshold.value()}

    def restore_gui_state(self, d: dict) -> None:
        if isinstance(d.get("tab"), int):
            self.tabs.setCurrentIndex(d["tab"])
        if isinstance(d.get("threshold"), (int, float)):
            self.threshold.setValue(float(d["threshold"]))


def uncertainty_top(std_px: np.ndarray) -> float:
    """The uncertainty legend's top: UNC_TOP × the median, or the 98th percentile when
    lower. Extrapolated edges are many times less certain than the observed middle: scaled
    to them, the middle, where a calibration is judged, would be one colour."""
    fin = std_px[np.isfinite(std_px)]
    if not fin.size:
        return 1.0
    return float(min(UNC_TOP * np.median(fin), np.percentile(fin, 98)))


def _edges(u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cell edges (n+1,) around evenly spaced sample centres u (n,), v (m,)."""
    du, dv = (u[1] - u[0]) if len(u) > 1 else 1.0, (v[1] - v[0]) if len(v) > 1 else 1.0
    return np.append(u - du / 2, u[-1] + du / 2), np.append(v - dv / 2, v[-1] + dv / 2)
