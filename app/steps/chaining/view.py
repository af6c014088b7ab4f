"""Step 3 — Pose chaining: the complete generic calibration as ``core`` records it.

Run a generic calibration (central / axial / non-central) in the background, then
step through its chain (which grids are in after each step, per-grid residual bars),
remove a grid and re-run, flip a grid's side (or, for planar grids, take the mirrored
solution: camera on the −z side of the reference grid), and look at the poses and the
ray bundle in 3D, the grid overlap with the suggested reference, the singular-value
spectrum with its nullity verdict, and the warnings. The state and the calls are the
:class:`ChainingPresenter`'s; this page only draws them.
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QAbstractItemView, QCheckBox, QComboBox, QHBoxLayout, QHeaderView,
                               QLabel, QListWidget, QPushButton, QSplitter, QTableWidget,
                               QTableWidgetItem)

from app.steps.base import StepPage, column, fill, row
from app.steps.chaining.presenter import GENERIC, ChainingPresenter, diagnostics
from app.steps.chaining.scene import short
from widgets.plots import BarPlot, MatrixView, SpectrumPlot
from widgets.run_control import RunControl
from widgets.view3d import RayPoseView, Scene


def display(text: str) -> str:
    """Core messages for a list widget: combining accents (σ̂) dropped."""
    return text.replace("\u0302", "")


class ChainingPage(StepPage):
    key = "chaining"
    title = "Pose chaining"
    refresh_on_show = True

    def __init__(self, ctx, parent=None):
        super().__init__(ctx, parent)
        self.presenter = p = ChainingPresenter(ctx, self)
        split = QSplitter()
        fill(QHBoxLayout(self.content), split, margins=False)
        split.addWidget(self._build_controls())
        center = QSplitter(Qt.Orientation.Vertical)
        self.view3d = RayPoseView()
        center.addWidget(self.view3d)
        self.bars = BarPlot("ray–point RMS per grid after this step", "RMS (target units)")
        center.addWidget(self.bars)
        center.setSizes([560, 240])
        split.addWidget(center)
        split.addWidget(self._build_diagnostics())
        split.setSizes([330, 700, 330])

        self.run_control.run_clicked.connect(self.run)
        self.run_control.bind(p.control)
        self.prev_btn.clicked.connect(lambda: p.set_step(p.step_index - 1))
        self.next_btn.clicked.connect(lambda: p.set_step(p.step_index + 1))
        self.all_btn.clicked.connect(lambda: p.set_step(len(p.calibration().steps) - 1
                                                        if p.calibration() else -1))
        self.steps.currentRowChanged.connect(p.set_step)
        self.remove_btn.clicked.connect(lambda: self._on_selected(p.exclude))
        self.restore_btn.clicked.connect(p.use_all)
        self.flip_btn.clicked.connect(lambda: self._on_selected(p.toggle_flip))
        self.mirror_box.toggled.connect(p.set_mirror)
        self.ref_btn.clicked.connect(lambda: self._on_selected(p.make_reference))
        self.model.currentIndexChanged.connect(lambda _i: p.set_model(self.model.currentData()))
        p.changed.connect(self.refresh)
        p.step_changed.connect(self._show_step)
        p.control.busy_changed.connect(self._busy)
        p.control.progress.connect(lambda _d, _t, message: message and self.summary.setText(message))
        p.control.failed.connect(lambda m: self.summary.setText(f"Calibration failed: {m}"))
        p.control.cancelled.connect(lambda: self.summary.setText("Calibration cancelled."))
        ctx.state.calibrations_changed.connect(self.refresh)
        ctx.state.matches_changed.connect(lambda i: None if i else self.refresh())
        self.refresh()

    def _build_controls(self):
        """The left column: model and Calibrate, the chain's steps, the grids."""
        self.model = QComboBox()
        for name, text in GENERIC:
            self.model.addItem(text, name)
        self.run_control = RunControl("Calibrate", stacked=True)
        self.run_control.row.insertWidget(0, self.model, 1)
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        self.prev_btn = QPushButton("◀ Previous step")
        self.next_btn = QPushButton("Add next grid ▶")
        self.all_btn = QPushButton("Final ▶▶")
        self.steps = QListWidget()
        self.steps.setWordWrap(True)
        self.grids = QTableWidget(0, 4)
        self.grids.setHorizontalHeaderLabels(["grid", "use", "flip", "ray–point RMS"])
        self.grids.verticalHeader().setVisible(False)
        self.grids.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.grids.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        head = self.grids.horizontalHeader()
        head.setSectionResizeMode(0, QHeaderView.ResizeMode.Stretch)
        for c in (1, 2, 3):
            head.setSectionResizeMode(c, QHeaderView.ResizeMode.ResizeToContents)
        self.remove_btn = QPushButton("Remove && re-run")
        self.restore_btn = QPushButton("Use all")
        self.ref_btn = QPushButton("Make reference")
        self.flip_btn = QPushButton("Flip side")
        self.flip_note = QLabel("Side of each grid: chosen by the same-half-ray rule; select a "
                                "grid and flip it to override it (flipped again, it returns to "
                                "the automatic side).")
        self.flip_note.setObjectName("hint")
        self.flip_note.setWordWrap(True)
        self.mirror_box = QCheckBox("Mirror: camera on the −z side of the reference grid")
        self.mirror_box.setToolTip("Planar grids have two mirror-image solutions "
                                   "(docs/algorithms.md §1); "
                                   "by default the camera is on the +z side of the reference grid")
        left, _lay = column(self.run_control, self.summary,
                            row(self.prev_btn, self.next_btn, self.all_btn),
                            (self.steps, 2), (self.grids, 2),
                            row(self.remove_btn, self.restore_btn, self.ref_btn, self.flip_btn),
                            self.flip_note, self.mirror_box)
        return left

    def _build_diagnostics(self):
        """The right column: overlap matrix, singular values, warnings."""
        right = QSplitter(Qt.Orientation.Vertical)
        self.overlap = MatrixView()
        self.reference_label = QLabel()
        self.reference_label.setWordWrap(True)
        right.addWidget(column((self.overlap, 1), self.reference_label)[0])
        self.spectrum = SpectrumPlot()
        self.verdict = QLabel()
        self.verdict.setObjectName("verdict")
        self.verdict.setWordWrap(True)
        right.addWidget(column((self.spectrum, 1), self.verdict)[0])
        self.warnings = QListWidget()
        self.warnings.setWordWrap(True)
        right.addWidget(column(QLabel("Warnings"), (self.warnings, 1))[0])
        return right

    # --- drawing -------------------------------------------------------------------------
    def model_label(self) -> str:
        return self.model.currentText()

    def _busy(self, busy: bool) -> None:
        if busy:
            self.summary.setText(f"Calibrating {self.model_label()}…")
        self._side_controls()

    def _side_controls(self) -> None:
        ready = self.presenter.sides_ready()
        self.flip_btn.setEnabled(ready)
        self.mirror_box.setEnabled(ready)

    def refresh(self) -> None:
        p = self.presenter
        if not self.ctx.state.matches.images:
            self.show_empty("Detect the target first (Images & target), then review the detections.",
                            "Go to Images & target", lambda: self.ctx.go_to("images"))
            return
        n = p.n_usable()
        if n < 3:
            self.show_empty(f"Generic calibration needs at least 3 usable images; there are {n}. "
                            "Restore rejected images or add more in Images & target.",
                            "Go to Detection review", lambda: self.ctx.go_to("review"))
            return
        self.show_content()
        self._sync_inputs()
        self.run_control.run_btn.setEnabled(p.job is None)
        self._side_controls()
        cal = p.calibration()
        if cal is None:
            if p.job is None:
                self.summary.setText(f"Not calibrated yet with the {self.model_label()} "
                                     "model: press Calibrate.")
            self.steps.clear()
            self.view3d.set_scene(Scene())
            self.bars.show_message(f"no calibration yet ({self.model_label()}): press Calibrate")
            self._fill_grids()
            self._fill_diagnostics()
            return
        if p.job is None:
            self.summary.setText(
                f"{self.model_label()}: {len(cal.image_ids)} grids posed · final reprojection "
                f"RMS <b>{cal.rms_px():.3f} px</b> (through the model, outliers left out; a "
                "step's “bundle ≈” is the bundle's first-order figure) · ray–point RMS "
                f"{cal.ray_point_rms():.4g} · {cal.time_s:.1f} s"
                + ("<br><span style='color:#ffcf70'>⚠ the matches changed since: press Calibrate "
                   "to update</span>" if p.stale() else ""))
        self.steps.blockSignals(True)
        self.steps.clear()
        for s in cal.steps:
            rms = (f" · bundle ≈ {s.reproj_rms_px:.3f} px" if s.reproj_rms_px is not None else "")
            grids = ", ".join(short(i) for i in s.image_ids)
            self.steps.addItem(display(f"{s.index}. {s.action}{': ' + grids if grids else ''}{rms}"
                                       f"\n   {s.message}"))
        self.steps.blockSignals(False)
        self._fill_diagnostics()
        p.set_step(p.latest_step())

    def _sync_inputs(self) -> None:
        """The model box and the mirror toggle show the presenter's settings."""
        p = self.presenter
        for w in (self.model, self.mirror_box):
            w.blockSignals(True)
        self.model.setCurrentIndex(max(self.model.findData(p.model_name), 0))
        self.mirror_box.setChecked(p.mirror)
        for w in (self.model, self.mirror_box):
            w.blockSignals(False)

    def _show_step(self, index: int) -> None:
        p = self.presenter
        cal = p.calibration()
        if cal is None:
            return
        if index >= 0:
            if self.steps.currentRow() != index:
                self.steps.blockSignals(True)
                self.steps.setCurrentRow(index)
                self.steps.blockSignals(False)
            self.prev_btn.setEnabled(index > 0)
            self.next_btn.setEnabled(index < len(cal.steps) - 1)
        grids_in, rms, new, scene = p.step_state()
        labels = p.grid_labels()
        self.bars.set_bars([labels.get(g, short(g)) for g in grids_in],
                           [rms.get(g, np.nan) for g in grids_in],
                           highlight={i for i, g in enumerate(grids_in) if g in new})
        self.view3d.set_scene(Scene(**scene))
        self._fill_grids()

    def _fill_grids(self) -> None:
        rows = self.presenter.grid_rows()
        self.grids.setRowCount(len(rows))
        # the plots label grids by these row numbers when there are many
        self.grids.verticalHeader().setVisible(len(rows) > 12)
        for r, (iid, used, flipped, rms, is_ref, posed) in enumerate(rows):
            cells = [short(iid) + (" (reference)" if is_ref else ""), "yes" if used else "removed",
                     "flipped" if flipped else "", rms if rms is not None else
                     ("" if posed else "not posed")]
            for c, text in enumerate(cells):
                it = QTableWidgetItem(text)
                it.setData(Qt.ItemDataRole.UserRole, iid)
                if not used:
                    it.setForeground(Qt.GlobalColor.gray)
                self.grids.setItem(r, c, it)

    def _fill_diagnostics(self) -> None:
        p = self.presenter
        cal = p.calibration()
        d = diagnostics(cal, p.model_name, p.reference)
        ids, sugg, ref = d["ids"], d["suggested"], d["reference"]
        if d["overlap"] is not None:
            order = [ids.index(i) for i in p.table_order(ids)]  # the grid table's order
            ids, m = [ids[k] for k in order], d["overlap"][np.ix_(order, order)]
            names = p.grid_labels()
            self.overlap.set_matrix(m, [names.get(i, short(i)) for i in ids],
                                    ids.index(sugg) if sugg in ids else None)
        else:
            self.overlap.show_message("grid overlap: after a calibration")
        text = []
        if sugg is not None:
            text.append(f"suggested reference grid: <b>{short(sugg)}</b> (overlaps the most others; "
                        "framed in the matrix)")
        if ref is not None:
            text.append(f"reference used: <b>{short(ref)}</b>"
                        + (" (your choice)" if ref == d["chosen"] else ""))
        self.reference_label.setText("<br>".join(text) if text else
                                     ("" if cal is None else "the core reported no overlap figures"))
        if d["sv"] is not None:
            self.spectrum.set_values(d["sv"], d["nullity"])
        else:
            self.spectrum.show_message("singular values: after a calibration" if cal is None
                                       else "no linear-system spectrum for this model")
        self.verdict.setText(d["verdict"])
        self.warnings.clear()
        for w in d["warnings"]:
            self.warnings.addItem("⚠ " + w)
        if cal is not None and not d["warnings"]:
            self.warnings.addItem("no warnings")

    # --- input -----------------------------------------------------------------------------
    def run(self):
        return self.presenter.run()

    def set_step(self, index: int) -> None:
        self.presenter.set_step(index)

    def selected_grid(self) -> str | None:
        rows = self.grids.selectionModel().selectedRows()
        if not rows:
            return None
        return self.grids.item(rows[0].row(), 0).data(Qt.ItemDataRole.UserRole)

    def _on_selected(self, action):
        g = self.selected_grid()
        if g is None:
            self.ctx.info("select a grid in the table first")
            return None
        return action(g)

    def badge(self) -> str:
        return self.presenter.badge()

    def gui_state(self) -> dict:
        return {"step": self.presenter.step_index}

    def restore_gui_state(self, d: dict) -> None:
        if isinstance(d.get("step"), int):
            self.presenter.set_step(d["step"])
