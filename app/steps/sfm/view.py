"""View of the "Structure from motion" step: widgets only (the work is in the presenter).

Left: the views (image, camera and where it came from: the session's model in use, a model
file or another session), the pair shown and the match editor (add: toggle "Add", click
in the left image then the right one; drag to move; click / Shift+drag to select; Delete;
Undo / Redo), Match and Reconstruct with progress and Cancel. Right: the 3D view (points,
each camera's ray bundle to its points coloured by re-projection error, the cameras'
positions), and tabs with the per-iteration BA cost, the degeneracy report, and the
planarity / orthogonality of point subsets chosen in the editor or by number.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QAbstractItemView, QComboBox, QFileDialog, QGroupBox,
                               QLabel, QLineEdit, QPushButton, QSplitter, QTableWidget,
                               QTableWidgetItem, QTabWidget, QVBoxLayout, QWidget)

from app.steps.base import StepPage, column, row
from app.steps.sfm.figures import format_rows
from app.steps.sfm.presenter import BA_CHOICES, SfmPresenter
from app.steps.sfm.scene3d import Recon3D, SfmView3D
from app.steps.sfm.texts import counts_line, report_html
from core.errors import RaycalError
from widgets.match_editor import MatchEditor
from widgets.run_control import RunControl

IMAGES = "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff)"
CAMERAS = "Model or session (*.json *.yaml *.yml *.txt);;All files (*)"
EMPTY_TEXT = ("Structure from motion across calibrated cameras: choose two or more images, "
              "each with its camera (the session's model, a model file or another session), "
              "match them, fix the matches by hand, and reconstruct points and poses.")
COST_PENS = {"ray-point": (80, 170, 255), "reprojection": (255, 150, 60)}


class SfmPage(StepPage):
    key = "sfm"
    title = "Structure from motion"

    def __init__(self, ctx, parent=None):
        super().__init__(ctx, parent)
        self.presenter = SfmPresenter(ctx, self)
        self.undo_stack = self.presenter.undo_stack   # joins the window's Edit ▸ Undo group
        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(self._left())
        split.addWidget(self._right())
        split.setStretchFactor(0, 3)
        split.setStretchFactor(1, 2)
        split.setSizes([860, 560])
        QVBoxLayout(self.content).addWidget(split)
        self.content.layout().setContentsMargins(0, 0, 0, 0)
        self._connect()
        extra = QPushButton("Choose images…")
        extra.clicked.connect(self.images_dialog)
        self.empty.layout().insertWidget(3, extra, 0, Qt.AlignmentFlag.AlignHCenter)
        self.refresh()

    # --- layout -------------------------------------------------------------------------------
    def _left(self) -> QWidget:
        self.table = QTableWidget(0, 2)
        self.table.setHorizontalHeaderLabels(["image", "camera"])
        self.table.horizontalHeader().setStretchLastSection(True)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setMaximumHeight(110)
        self.table.verticalHeader().hide()
        self.session_cam = QPushButton("Session model")
        self.session_cam.setToolTip("The selected image's camera: the model in use of this session")
        self.file_cam = QPushButton("Load camera…")
        self.file_cam.setToolTip("The selected image's camera from a model file (JSON, OpenCV YAML, "
                                 "COLMAP) or another session (its model in use)")
        self.images_btn, self.demo_btn = QPushButton("Images…"), QPushButton("Simulated demo")
        views = QGroupBox("Images and cameras")
        fill_box = QVBoxLayout(views)
        fill_box.addWidget(self.table)
        fill_box.addLayout(row(self.images_btn, self.demo_btn, None, self.session_cam, self.file_cam))
        self.pair_a, self.pair_b = QComboBox(), QComboBox()
        for c in (self.pair_a, self.pair_b):
            c.setMinimumWidth(190)
        self.add_btn = QPushButton("Add")
        self.add_btn.setCheckable(True)
        self.add_btn.setToolTip("Add matches: click in the left image, then in the right one")
        self.del_btn, self.reject_btn = QPushButton("Delete"), QPushButton("Reject")
        self.accept_btn = QPushButton("Accept")
        self.undo_btn, self.redo_btn = QPushButton("Undo"), QPushButton("Redo")
        self.counts = QLabel()
        self.counts.setWordWrap(True)
        self.editor = MatchEditor()
        self.ba_combo = QComboBox()
        self.ba_combo.addItems(BA_CHOICES)
        self.match_btn = QPushButton("Match")
        self.match_btn.setToolTip("SIFT between every pair of images, filtered by the epipolar "
                                  "constraint of the calibrated rays (replaces the matches; undoable)")
        self.run_control = RunControl("Reconstruct", fmt="{message} %p%")
        for w in (self.ba_combo, QLabel("bundle adjustment"), self.match_btn):
            self.run_control.row.insertWidget(0, w)
        w, _ = column(views,
                      row(QLabel("pair"), self.pair_a, QLabel("↔"), self.pair_b, None),
                      row(self.add_btn, self.del_btn, self.reject_btn, self.accept_btn,
                          self.undo_btn, self.redo_btn, (self.counts, 1)),
                      (self.editor, 1), self.run_control)
        return w

    def _right(self) -> QWidget:
        self.view3d = SfmView3D()
        self.cost = pg.PlotWidget(background=(30, 32, 36))
        self.cost.setLabel("left", "cost / start cost")
        self.cost.setLabel("bottom", "iteration")
        self.cost.setYRange(0, 1.05)
        self.cost.showGrid(x=True, y=True, alpha=0.25)
        self.cost.addLegend()
        self.report = QLabel()
        self.report.setWordWrap(True)
        self.report.setAlignment(Qt.AlignmentFlag.AlignTop | Qt.AlignmentFlag.AlignLeft)
        self.report.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.tabs = QTabWidget()
        self.tabs.addTab(self.cost, "BA cost")
        self.tabs.addTab(self.report, "Degeneracy report")
        self.tabs.addTab(self._measure_tab(), "Planarity && orthogonality")
        self.export_ply, self.export_json = QPushButton("Export points (PLY)…"), QPushButton("Export poses (JSON)…")
        split = QSplitter(Qt.Orientation.Vertical)
        split.addWidget(self.view3d)
        split.addWidget(self.tabs)
        split.setSizes([520, 300])
        w, _ = column((split, 1), row(None, self.export_ply, self.export_json))
        return w

    def _measure_tab(self) -> QWidget:
        self.subset_edit = {k: QLineEdit() for k in ("A", "B")}
        self.subset_btn = {k: QPushButton(f"{k} ← selected matches") for k in ("A", "B")}
        for k, e in self.subset_edit.items():
            e.setPlaceholderText("point numbers, e.g. 0-20, 25")
            e.setToolTip(f"Subset {k}: rows of the reconstructed points (or select matches in "
                         "the editor and press the button)")
        self.measure_text = QLabel("Choose subsets A (and B) of the reconstructed points: the "
                                   "planarity of each, and the angle between their planes.")
        self.measure_text.setWordWrap(True)
        self.measure_btn = QPushButton("Measure")
        w, _ = column(row(QLabel("A"), (self.subset_edit["A"], 1), self.subset_btn["A"]),
                      row(QLabel("B"), (self.subset_edit["B"], 1), self.subset_btn["B"]),
                      row(self.measure_btn, None), self.measure_text, None, margins=True)
        return w

    # --- wiring -------------------------------------------------------------------------------
    def _connect(self) -> None:
        p, ed = self.presenter, self.editor
        self.demo_btn.clicked.connect(p.load_demo)
        self.images_btn.clicked.connect(self.images_dialog)
        self.session_cam.clicked.connect(lambda: self._guard(p.use_session_camera, self._row()))
        self.file_cam.clicked.connect(self.camera_dialog)
        self.pair_a.activated.connect(self._pair_chosen)
        self.pair_b.activated.connect(self._pair_chosen)
        self.add_btn.toggled.connect(ed.set_add_mode)
        self.del_btn.clicked.connect(ed.delete_selected)
        self.reject_btn.clicked.connect(lambda: self._guard(p.set_outliers, ed.selected, True))
        self.accept_btn.clicked.connect(lambda: self._guard(p.set_outliers, ed.selected, False))
        self.undo_btn.clicked.connect(self.undo_stack.undo)
        self.redo_btn.clicked.connect(self.undo_stack.redo)
        self.undo_stack.canUndoChanged.connect(self.undo_btn.setEnabled)
        self.undo_stack.canRedoChanged.connect(self.redo_btn.setEnabled)
        ed.match_added.connect(lambda *a: self._guard(p.add_match, *a))
        ed.match_moved.connect(lambda *a: self._guard(p.move_match, *a))
        ed.delete_requested.connect(lambda idx: self._guard(p.delete_matches, idx))
        self.ba_combo.currentTextChanged.connect(lambda t: setattr(p, "ba", t))
        self.match_btn.clicked.connect(p.match)
        self.run_control.run_clicked.connect(p.reconstruct)
        self.run_control.bind(p.control)
        p.control.busy_changed.connect(self._busy)
        p.control.cancelled.connect(lambda: self.ctx.info("structure from motion: cancelled"))
        p.changed.connect(self.refresh)
        p.matches_changed.connect(self._draw_matches)
        p.result_changed.connect(self._draw_result)
        for k in ("A", "B"):
            self.subset_btn[k].clicked.connect(lambda _c=False, k=k: self._subset_from_selection(k))
        self.measure_btn.clicked.connect(self.measure)
        p.measured.connect(self.measure_text.setText)
        self.export_ply.clicked.connect(lambda: self._export("points.ply", "PLY (*.ply)", p.export_points))
        self.export_json.clicked.connect(lambda: self._export("poses.json", "JSON (*.json)", p.export_poses))

    def _guard(self, fn, *args) -> None:
        """Run a presenter call; a refusal (RaycalError) becomes a message, never a traceback."""
        try:
            fn(*args)
        except RaycalError as e:
            self.ctx.error(str(e).splitlines()[0])

    def _row(self) -> int:
        r = self.table.currentRow()
        return r if r >= 0 else 0

    def _busy(self, on: bool) -> None:
        for w in (self.match_btn, self.demo_btn, self.images_btn, self.session_cam, self.file_cam,
                  self.ba_combo):
            w.setEnabled(not on)

    def _pair_chosen(self, *_):
        self.presenter.set_pair(self.pair_a.currentIndex(), self.pair_b.currentIndex())

    # --- dialogs ------------------------------------------------------------------------------
    def images_dialog(self) -> None:
        paths, _ = QFileDialog.getOpenFileNames(self, "Images of calibrated cameras", "", IMAGES)
        if paths:
            self._guard(self.presenter.set_images, paths)

    def camera_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Camera: a model file or a session's session.json",
                                              "", CAMERAS)
        if path:
            self._guard(self.presenter.load_camera, self._row(), path)

    def _export(self, default: str, filt: str, fn) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Export", default, filt)
        if path:
            try:
                fn(path)
                self.ctx.info(f"wrote {path}")
            except (RaycalError, OSError) as e:
                self.ctx.error(str(e).splitlines()[0])

    # --- subsets ------------------------------------------------------------------------------
    def _subset_from_selection(self, key: str) -> None:
        rows = self.presenter.point_rows_of_matches(self.editor.selected)
        self.subset_edit[key].setText(format_rows(rows))

    def measure(self) -> None:
        self._guard(self.presenter.measure_text_subsets, self.subset_edit["A"].text(),
                    self.subset_edit["B"].text())

    # --- display ------------------------------------------------------------------------------
    def refresh(self) -> None:
        p = self.presenter
        if not p.views:
            self.show_empty(EMPTY_TEXT, "Load the simulated demo", p.load_demo)
            self.status_changed.emit()
            return
        self.show_content()
        self.table.setRowCount(len(p.views))
        for k, v in enumerate(p.views):
            h, w = v.image.shape[:2]
            self.table.setItem(k, 0, QTableWidgetItem(f"{k}: {v.name} ({w}×{h})"))
            self.table.setItem(k, 1, QTableWidgetItem(v.source))
        self.table.resizeColumnToContents(0)
        self.table.resizeRowsToContents()
        names = [f"{k}: {v.name}" for k, v in enumerate(p.views)]
        for combo, k in ((self.pair_a, p.pair[0]), (self.pair_b, p.pair[1])):
            combo.blockSignals(True)
            combo.clear()
            combo.addItems(names)
            combo.setCurrentIndex(k)
            combo.blockSignals(False)
        a, b = p.pair
        self.editor.set_images(p.views[a].image, p.views[b].image)
        self._draw_matches()
        self._draw_result()
        self.status_changed.emit()

    def _draw_matches(self) -> None:
        m = self.presenter.matches()
        self.editor.set_matches(m.pixels_a, m.pixels_b, m.status)
        self.counts.setText(counts_line(m, self.presenter.ready(), self.presenter.stale))
        self.status_changed.emit()

    def _draw_result(self) -> None:
        p = self.presenter
        self.report.setText(report_html(p.report(), p.views, p.rms_px()))
        self.cost.clear()
        for name, h in p.histories().items():
            if len(h) and h[0] > 0:
                pen = pg.mkPen(COST_PENS.get(name, (200, 200, 200)), width=2)
                self.cost.plot(np.arange(len(h)), h / h[0], symbol="o", symbolSize=5, pen=pen,
                               symbolBrush=pen.color(),
                               name=f"{name}: ½Σ‖r‖² {h[0]:.3g} → {h[-1]:.3g}, {len(h) - 1} it.")
        self.export_ply.setEnabled(p.result is not None)
        self.export_json.setEnabled(p.result is not None)
        self.view3d.show_reconstruction(None if p.result is None else Recon3D(**p.scene_data()))

    def badge(self) -> str:
        p = self.presenter
        if p.result is not None:
            return f"{p.report().get('n_points', 0)} points"
        n = sum(int(m.used().sum()) for m in p.pairs.values())
        return f"{n} matches" if p.pairs else (f"{len(p.views)} images" if p.views else "")

    def gui_state(self) -> dict:
        """The step saved with the session: views, cameras, matches, options, subset texts,
        the last reconstruction."""
        return self.presenter.gui_state({k: e.text() for k, e in self.subset_edit.items()})

    def restore_gui_state(self, d: dict) -> None:
        subsets = self.presenter.restore_gui_state(d)
        self.ba_combo.setCurrentText(self.presenter.ba)
        for k, e in self.subset_edit.items():
            e.setText(subsets.get(k, ""))
