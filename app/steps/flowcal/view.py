"""View of the Self-calibration step (flow curves): widgets only.

Left: the image sequences (one per motion, with its type), Θ from the hop counts, the
selected curve and the edit buttons. Centre: the flow editor over the selected
sequence's first frame (hop chains, fitted curves, the draggable centre pixel).
Right: the cones in 3D, the ray-angle difference to a grid calibration of the same
camera, and the solver's report.
"""
from __future__ import annotations

import numpy as np
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFileDialog, QHBoxLayout,
                               QLabel, QListWidget, QPlainTextEdit, QPushButton, QTabWidget,
                               QVBoxLayout)

from app.steps.base import StepPage, column, row
from app.steps.flowcal.presenter import MODEL_NAME, FlowcalPresenter
from core.selfcal.flow_curves import CURVE_FORMS, MOTION_KINDS
from widgets.flow_editor import FlowEditor
from widgets.image_map import ImageMap
from widgets.run_control import RunControl
from widgets.view3d import RayPoseView, Scene


class FlowcalPage(StepPage):
    key = "flowcal"
    title = "Self-calibration"

    def __init__(self, ctx, parent=None):
        super().__init__(ctx, parent)
        self.presenter = p = FlowcalPresenter(ctx, self)
        self.undo_stack = p.undo_stack   # joins the window's Edit ▸ Undo group
        self.current: str | None = None
        self._scene_key = ()      # what the 3D view shows (never equal to a real key at first)
        lay = QVBoxLayout(self.content)
        lay.addLayout(self._top_bar())
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        lay.addLayout(row((self.summary, 1), self.source))
        body = QHBoxLayout()
        body.addWidget(self._left_column(), 0)
        self.editor = FlowEditor()
        body.addWidget(self.editor, 1)
        body.addWidget(self._right_tabs(), 1)
        lay.addLayout(body, 1)
        self._connect()
        self.refresh()

    # --- building -------------------------------------------------------------------------
    def _top_bar(self) -> QHBoxLayout:
        self.demo_button = QPushButton("Load simulated demo")
        self.add_kind = QComboBox()
        self.add_kind.addItems(MOTION_KINDS)
        self.add_button = QPushButton("Add sequence…")
        self.add_button.setToolTip("Images (or a folder) of one motion: a pure rotation about an "
                                   "axis through the camera centre, or a pure translation")
        self.run_control = RunControl("Compute flow curves", fmt="{message} %p%")
        self.run_control.progress.setMinimumWidth(240)
        self.solve_button = QPushButton("Self-calibrate")
        self.solve_button.setObjectName("primary")
        self.run_control.row.insertWidget(1, self.solve_button)
        self.source = QLabel()
        self.source.setObjectName("note")
        return row(self.demo_button, QLabel("motion"), self.add_kind, self.add_button,
                   (self.run_control, 1))

    def _left_column(self):
        self.seq_list = QListWidget()
        self.seq_list.setMaximumHeight(110)
        self.remove_button = QPushButton("Remove sequence")
        self.thetas = QLabel()
        self.thetas.setWordWrap(True)
        self.curve_info = QLabel("Click a curve to select it.")
        self.curve_info.setWordWrap(True)
        self.delete_button = QPushButton("Delete curve")
        self.split_button = QPushButton("Split at ✕")
        self.merge_note = QLabel("Merge: select a curve, then shift-click the one to append.")
        self.merge_note.setWordWrap(True)
        self.redraw_button = QPushButton("Redraw (drag on the image)")
        self.redraw_button.setCheckable(True)
        self.closed_box = QCheckBox("closed, hops once around")
        self.hop_count = QDoubleSpinBox()
        self.hop_count.setRange(2.01, 10_000.0)
        self.hop_count.setDecimals(2)
        self.form = QComboBox()
        self.form.addItems(("auto", *CURVE_FORMS))
        self.form.setToolTip("auto: an ellipse for a rotation, a line for a translation, a "
                             "spline where these do not fit")
        self.refit_button = QPushButton("Re-fit")
        self.undo_button, self.redo_button = QPushButton("Undo"), QPushButton("Redo")
        w, _lay = column(QLabel("Sequences (one per motion)"), self.seq_list, self.remove_button,
                         self.thetas, QLabel("Selected curve"), self.curve_info,
                         row(self.delete_button, self.split_button), self.merge_note,
                         self.redraw_button, row(self.closed_box, self.hop_count),
                         row(self.form, self.refit_button), row(self.undo_button, self.redo_button),
                         None)
        w.setMaximumWidth(310)
        return w

    def _right_tabs(self) -> QTabWidget:
        self.tabs = QTabWidget()
        self.view3d = RayPoseView()
        self.cones_note = QLabel("The cones of the rotations' flow curves (and the planes of the "
                                 "translations') are drawn here once the camera is self-calibrated.")
        self.cones_note.setWordWrap(True)
        self.cones_note.setObjectName("note")
        cones, _lay = column(self.cones_note, (self.view3d, 1))
        self.diff_map = ImageMap("ray-angle difference to the grid calibration")
        self.report = QPlainTextEdit()
        self.report.setReadOnly(True)
        self.tabs.addTab(cones, "Cones (3D)")
        self.tabs.addTab(self.diff_map, "vs grid calibration")
        self.tabs.addTab(self.report, "Report")
        self.tabs.currentChanged.connect(lambda _i: self._draw_3d())
        return self.tabs

    def _connect(self) -> None:
        p, ed = self.presenter, self.editor
        self.demo_button.clicked.connect(p.load_demo)
        self.add_button.clicked.connect(self.add_sequence_dialog)
        self.run_control.run_clicked.connect(p.compute)
        self.run_control.bind(p.control)
        self.solve_button.clicked.connect(p.solve)
        p.control.busy_changed.connect(self._busy)
        p.control.cancelled.connect(lambda: self.summary.setText("Cancelled."))
        p.changed.connect(self.refresh)
        self.seq_list.currentRowChanged.connect(self._sequence_selected)
        self.remove_button.clicked.connect(lambda: self.current and p.remove_sequence(self.current))
        ed.curve_selected.connect(lambda _c, _k: self._show_curve())
        ed.centre_moved.connect(lambda u, v: self.current and p.move_centre(self.current, u, v))
        ed.merge_requested.connect(lambda a, b: self.current and p.merge_curves(self.current, a, b))
        ed.delete_requested.connect(lambda c: self.current and p.delete_curve(self.current, c))
        ed.stroke_drawn.connect(self._stroke)
        self.delete_button.clicked.connect(lambda: self._on_curve(p.delete_curve))
        self.split_button.clicked.connect(
            lambda: self._on_curve(lambda n, c: p.split_curve(n, c, ed.selected_pixel)))
        self.redraw_button.toggled.connect(ed.set_draw_mode)
        self.closed_box.clicked.connect(self._closed_clicked)
        self.refit_button.clicked.connect(
            lambda: self._on_curve(lambda n, c: p.refit(n, c, None if self.form.currentIndex() == 0
                                                        else self.form.currentText())))
        self.undo_button.clicked.connect(self.undo_stack.undo)
        self.redo_button.clicked.connect(self.undo_stack.redo)
        self.undo_stack.canUndoChanged.connect(self.undo_button.setEnabled)
        self.undo_stack.canRedoChanged.connect(self.redo_button.setEnabled)
        self.ctx.state.calibrations_changed.connect(self._draw_difference)

    # --- input forwarding -------------------------------------------------------------------
    def add_sequence_dialog(self) -> None:
        files, _ = QFileDialog.getOpenFileNames(self, "Images of one motion", "",
                                                "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff *.pgm)")
        if files:
            self.presenter.add_sequence(files, self.add_kind.currentText())

    def _on_curve(self, fn) -> None:
        if self.current is not None and self.editor.selected >= 0:
            fn(self.current, self.editor.selected)

    def _stroke(self, pts) -> None:
        self.redraw_button.setChecked(False)
        self._on_curve(lambda n, c: self.presenter.redraw_curve(n, c, pts))

    def _closed_clicked(self, on: bool) -> None:
        self._on_curve(lambda n, c: self.presenter.set_closed(
            n, c, on, self.hop_count.value() if on and self._curve().hops else None))

    def _sequence_selected(self, k: int) -> None:
        seqs = self.presenter.sequences
        self.current = seqs[k].name if 0 <= k < len(seqs) else None
        self.editor.select(-1)
        self._draw_editor(keep_view=False)
        self._draw_3d()

    def _busy(self, on: bool) -> None:
        for w in (self.demo_button, self.add_button, self.remove_button):
            w.setEnabled(not on)
        self.editor.centre.movable = not on
        self._enable_runs()

    def _enable_runs(self) -> None:
        """Compute: sequences of images to compute (presenter.to_compute); Self-calibrate: some flows."""
        p, idle = self.presenter, self.presenter.job is None
        self.run_control.run_btn.setEnabled(idle and bool(p.to_compute()))
        self.solve_button.setEnabled(idle and bool(p.flows))

    # --- display ----------------------------------------------------------------------------
    def refresh(self) -> None:
        self._draw()
        self.status_changed.emit()

    def _draw(self) -> None:
        p = self.presenter
        if not p.has_input():
            self.current = None
            self.show_empty("Self-calibration needs no target: image sequences of pure rotations "
                            "(about axes through the camera centre) and pure translations. Add a "
                            "sequence per motion above, or try the simulated demo.",
                            "Load simulated demo", p.load_demo)
            return
        self.show_content()
        self.source.setText(p.source)
        names = [s.name for s in p.sequences]
        if self.current not in names:
            self.current = names[0]
        self.seq_list.blockSignals(True)
        self.seq_list.clear()
        for s in p.sequences:
            f = p.flows.get(s.name)
            self.seq_list.addItem(f"{s.name} · {s.kind} · "
                                  + (f"{len(s.paths)} images · " if s.paths else "")
                                  + (f"{len(f.curves)} curves" if f else "not computed"))
        self.seq_list.setCurrentRow(names.index(self.current))
        self.seq_list.blockSignals(False)
        self.thetas.setText("<br>".join(
            f"Θ {n}: " + (f"<b>{t:.3f}°</b> per hop ({k} closed hop chains)" if t is not None
                          else "unknown (no closed hop chain)") for n, t, k in p.thetas()))
        self.report.setPlainText(p.report)
        self._enable_runs()
        self.summary.setText(self._summary_text())
        self._draw_editor(keep_view=True)
        self._draw_3d()
        self._draw_difference()

    def _summary_text(self) -> str:
        p = self.presenter
        if p.refused:
            return f"<span style='color:#ff8a70'>{p.report}</span>"
        if p.ambiguity == "affine":
            return ("Translations only: the rays are known up to an affine transform (see the "
                    "Report); add two rotations for a metric model.")
        if p.solved():
            return (f"Self-calibrated: the model is <b>{MODEL_NAME}</b>, in use for Perspective views "
                    "and Export." + (" <span style='color:#ffcf70'>⚠ The curves were edited since: "
                                     "press Self-calibrate again.</span>" if p.stale else ""))
        missing = [s.name for s in p.sequences if s.name not in p.flows]
        if missing:
            return f"Press Compute flow curves ({', '.join(missing)} not computed yet)."
        adv = p.advice()
        if adv is not None:
            line = (f"Four translations: {adv.message}." if adv.suits else
                    f"<span style='color:#ffcf70'>⚠ Four translations: {adv.message}.</span>")
            return line + " Then press Self-calibrate (rays up to an affine transform)."
        return "Edit the curves if needed, then press Self-calibrate (two rotations and one translation)."

    def _draw_editor(self, keep_view: bool) -> None:
        p = self.presenter
        if self.current is None:
            self.editor.set_flow(None)
            return
        img = p.frame(self.current)
        if img is None and p.image_size is not None:
            w, h = p.image_size
            img = np.full((h, w), 38, np.uint8)
        self.editor.set_image(img, keep_view=keep_view)
        self.editor.set_flow(p.flows.get(self.current))
        self._show_curve()

    def _curve(self):
        f = self.presenter.flows.get(self.current) if self.current else None
        k = self.editor.selected
        return f.curves[k] if f is not None and 0 <= k < len(f.curves) else None

    def _show_curve(self) -> None:
        c = self._curve()
        for w in (self.delete_button, self.split_button, self.closed_box, self.refit_button):
            w.setEnabled(c is not None)
        self.hop_count.setEnabled(c is not None and c.hops)
        if c is None:
            self.curve_info.setText("Click a curve to select it.")
            return
        self.closed_box.setChecked(c.closed)
        if c.hop_count:
            self.hop_count.setValue(c.hop_count)
        kind = "hop chain" if c.hops else "sampled curve"
        hops = (f", {c.hop_count:.2f} hops around → Θ {360.0 / c.hop_count:.3f}°"
                if c.hop_count else "")
        fit = f", {c.fit.form} fit RMS {c.fit.rms:.3f} px" if c.fit is not None else ", not fitted"
        self.curve_info.setText(f"curve {self.editor.selected}: {len(c.pixels)} pixels, {kind}, "
                                f"{'closed' if c.closed else 'open'}{hops}{fit}"
                                + (", edited" if c.edited else ""))
        self._draw_3d()

    def _draw_3d(self) -> None:
        """Re-render the cones when they are on show and the model, the flows or the
        selection changed (an off-screen render takes a while)."""
        p = self.presenter
        model = p.model()
        key = None if model is None else (id(model), self.current, self.editor.selected,
                                          tuple(id(f) for f in p.flows.values()))
        if key == self._scene_key or (key is not None and self.tabs.currentIndex() != 0):
            return
        self._scene_key = key
        scene = p.cone_scene(self.current, self.editor.selected)
        self.cones_note.setVisible(scene is None)
        self.view3d.set_scene(Scene(**scene) if scene else Scene())

    def _draw_difference(self) -> None:
        p, m = self.presenter, self.diff_map
        out = p.difference_map()
        m.clear()
        if out is None:
            m.set_note("Shown once the model is self-calibrated, when the session holds a grid "
                       "calibration of the same camera (same image size)."
                       if p.model() is None or p.grid_calibration()[0] is None
                       else "The two models share no rays.")
            return
        name, diff = out
        m.set_title(f"ray angle {MODEL_NAME} vs {name} (best rotation)")
        m.set_sensor(p.image_size)
        m.set_map(diff.values, diff.u_edges, diff.v_edges, "Δ angle (°)")
        m.set_note(diff.summary())

    def badge(self) -> str:
        p = self.presenter
        if p.solved():
            return "self-calibrated"
        if not p.has_input():
            return "no target needed"
        return f"{len(p.flows)}/{len(p.sequences)} flows"
