"""Step 4 — Model comparison: every applicable model fitted and cross-validated in the
background; the table with the recommended model marked; for the selected model a
residual histogram and the residual vector field over the image; the user keeps one.
The state and the calls are the :class:`ComparisonPresenter`'s; this page draws them."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QLabel, QPushButton,
                               QSplitter, QVBoxLayout)

from app.images import ImageCache
from app.steps.base import StepPage, column, fill, row
from app.steps.comparison.presenter import ComparisonPresenter
from core.calib.spline import KNOT_TOLERANCE
from widgets.image_view import ImageCanvas
from widgets.model_table import ModelTable
from widgets.plots import CurvePlot, HistogramPlot
from widgets.run_control import RunControl


def nice_length(x: float) -> float:
    """The largest 1, 2 or 5 × 10^k not above ``x`` (> 0): a scale bar's length."""
    if not np.isfinite(x) or x <= 0:
        return 1.0
    e = 10.0 ** np.floor(np.log10(x))
    return float(max(m * e for m in (1, 2, 5) if m * e <= x * (1 + 1e-9)))


class ComparisonPage(StepPage):
    key = "comparison"
    title = "Model comparison"
    refresh_on_show = True

    def __init__(self, ctx, cache: ImageCache, parent=None):
        super().__init__(ctx, parent)
        self.cache = cache
        self.presenter = p = ComparisonPresenter(ctx, self)
        self.selected: str | None = None
        self.run_control = RunControl("Compare models", fmt="{message}", done_text="done")
        self.choose_btn = QPushButton("Use the selected model")
        self.run_control.row.addWidget(self.choose_btn)
        self.model_boxes: dict[str, QCheckBox] = {}
        for name in p.model_names:
            self.model_boxes[name] = QCheckBox(name)
        self.cv = QCheckBox("cross-validate (5 folds, slower; needed for a recommendation)")
        pick = row(QLabel("Models:"), *self.model_boxes.values())
        pick.addSpacing(16)
        pick.addWidget(self.cv)
        pick.addStretch(1)
        self.table = ModelTable()
        self.reason = QLabel()
        self.reason.setWordWrap(True)
        self.reason.setObjectName("verdict")
        split = QSplitter(Qt.Orientation.Vertical)
        split.addWidget(column((self.table, 1), self.reason)[0])
        split.addWidget(self._build_residuals())
        split.setSizes([300, 480])
        fill(QVBoxLayout(self.content), self.run_control, pick, (split, 1), margins=False)
        self._show_choice()

        self.run_control.run_clicked.connect(self.run)
        self.run_control.bind(p.control)
        self.choose_btn.clicked.connect(lambda: self.choose(self.table.selected_name()))
        for cb in (*self.model_boxes.values(), self.cv):
            cb.toggled.connect(self._ticked)
        p.changed.connect(self._show_choice)
        self.table.model_selected.connect(self.show_model)
        self.scale.valueChanged.connect(lambda: self.show_model(self.selected))
        self.field_image.currentIndexChanged.connect(lambda: self.show_model(self.selected))
        ctx.state.reset.connect(self.refresh)
        ctx.state.calibrations_changed.connect(self.refresh)
        ctx.state.chosen_changed.connect(lambda _n: self.refresh())
        ctx.state.matches_changed.connect(lambda i: None if i else self.refresh())
        self.refresh()

    def _build_residuals(self) -> QSplitter:
        """Bottom half: the histogram and the residual vector field."""
        bottom = QSplitter()
        self.hist = HistogramPlot()
        self.knots = CurvePlot("", "inner CV RMS (px)", "knots across the image")
        self.knots.setToolTip("the cross-validation on the training images that chose the "
                              "spline's control-point spacing: the fewest knots whose CV RMS "
                              f"is within {KNOT_TOLERANCE:.0%} of the lowest")
        bottom.addWidget(column((self.hist, 1), (self.knots, 1))[0])
        self.field_title = QLabel("residual vectors over the image")
        self.scale = QDoubleSpinBox()
        self.scale.setRange(1, 1000)
        self.scale.setValue(20)
        self.field_image = QComboBox()
        self.field_image.setToolTip("the image whose residual vectors are drawn")
        self.field_image.setMinimumContentsLength(14)
        self.field = ImageCanvas()
        bar = row(QLabel("image"), self.field_image, QLabel("arrow scale ×"), self.scale, None)
        bottom.addWidget(column(bar, self.field_title, (self.field, 1))[0])
        bottom.setSizes([500, 700])
        return bottom

    def _ticked(self) -> None:
        self.presenter.set_models(self.selected_models(), self.cv.isChecked())

    def _show_choice(self) -> None:
        """The check boxes show the presenter's models and cross-validation choice."""
        p = self.presenter
        ticks = [(cb, n in p.models) for n, cb in self.model_boxes.items()] + [(self.cv, p.cv)]
        for cb, on in ticks:
            cb.blockSignals(True)
            cb.setChecked(on)
            cb.blockSignals(False)

    def refresh(self) -> None:
        st = self.ctx.state
        if not st.matches.images:
            self.show_empty("Detect and review the target first; then compare the models here.",
                            "Go to Images & target", lambda: self.ctx.go_to("images"))
            return
        self.show_content()
        self.run_control.run_btn.setToolTip("fit and cross-validate every applicable model")
        rec = st.comparison.recommended if st.comparison is not None else None
        self.table.set_rows(self.presenter.rows(), rec, st.chosen)
        self.reason.setText("<br>".join(self.presenter.summary_lines()))
        if self.table.selected_name():
            self.show_model(self.table.selected_name())
        self.status_changed.emit()

    def show_model(self, name: str | None) -> None:
        self.selected = name
        self._fill_images(name)
        curve = self.presenter.knot_curve(name)
        self.knots.setVisible(curve is not None)
        if curve is not None:
            x, y, (nx, ny) = curve
            self.knots.set_curve(x, y, nx)
            self.knots.setTitle(f"{name}: {nx} × {ny} control points, chosen by cross-validation",
                                color="#c8ccd4", size="10pt")
        field = self.presenter.residual_field(name, self.field_image.currentData())
        if field is None:
            self.hist.reset()
            self.field.clear_lines()
            self.field_title.setText("no residuals for this model (run the comparison)")
            return
        errors, pixels, vectors, path, iid = field
        self.hist.set_values(errors)
        self.hist.setTitle(f"{name}: reprojection residuals, every image", color="#c8ccd4", size="10pt")
        img = self.cache.get(path) if path is not None else None
        self.field.set_image(None if img is None else (img * 0.45).astype(np.uint8), keep_view=True)
        self.field.clear_lines()
        k = self.scale.value()
        if len(pixels):
            self.field.add_arrows(pixels, vectors, scale=k)
            w = self.field.image_shape[1] if self.field.image_shape else 1000
            bar = nice_length(0.12 * w / k)
            self.field.add_scale_bar(bar * k, f"{bar:g} px residual (arrows ×{k:g})")
        self.field_title.setText(f"{name}: residual vectors of {iid or 'no image'} (×{k:g}), "
                                 f"{len(pixels)} observations")

    def _fill_images(self, name: str | None) -> None:
        """The image chooser lists the images with residuals under ``name``; keeps the choice."""
        ids, keep = self.presenter.residual_images(name), self.field_image.currentData()
        if ids == [self.field_image.itemData(i) for i in range(self.field_image.count())]:
            return
        self.field_image.blockSignals(True)
        self.field_image.clear()
        for iid in ids:
            self.field_image.addItem(iid, iid)
        self.field_image.setCurrentIndex(max(0, ids.index(keep)) if keep in ids else 0)
        self.field_image.blockSignals(False)

    # --- input -----------------------------------------------------------------------------
    def choose(self, name: str | None) -> None:
        self.presenter.choose(name)

    def run(self):
        return self.presenter.run()

    def selected_models(self) -> tuple[str, ...]:
        return tuple(n for n, cb in self.model_boxes.items() if cb.isChecked())

    def set_models(self, names, cv: bool = True) -> None:
        self.presenter.set_models(names, cv)

    def badge(self) -> str:
        return self.presenter.badge()

    def gui_state(self) -> dict:
        return {"models": list(self.presenter.models), "cv": self.presenter.cv,
                "selected": self.table.selected_name()}

    def restore_gui_state(self, d: dict) -> None:
        if isinstance(d.get("models"), list):
            self.set_models(d["models"], bool(d.get("cv", True)))
        if d.get("selected"):
            self.table.select_name(d["selected"])
