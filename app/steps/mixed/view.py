"""Step "Mixed cameras": epipolar geometry of two images taken by different kinds of camera.

See docs/epipolar.md §7. Load an image pair and choose each camera's kind
(perspective, affine, para-catadioptric, hyperbolic, division distortion); the
catalogue entry of the pair (size and lifting of F, rank, dof, minimum count) is shown
at once, and a pair without a bilinear form is refused with the reason. Import
correspondences (CSV ``u1,v1,u2,v2[,plane]``), detect them (chessboards through
``core.targets``, one plane per board; or SIFT matching) and edit them by clicking (Edit:
click image 1 then image 2 to add a pair; drag a point to move it; Del removes the
selected pair; Undo / Redo). Estimate F (linear, or LO-RANSAC) in the background with
inliers green and outliers red and the epipolar distances in pixels; in Explore mode a
click in one image draws its epipolar line, circle, conic or line pair in the other,
with the epipoles. The calibration box runs the para self-calibration from a plane
homography, from F plus a known image centre, the refused "para from one F" with its
reason, and the calibration transfer (perspective focal length from a calibrated para
camera). The pair and its correspondences are saved with the session.

This module is the view: widgets, forwarding to :class:`MixedPresenter`, redrawing
from its state and signals.
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import (QFileDialog, QGroupBox, QHBoxLayout, QLabel, QPushButton,
                               QScrollArea, QSplitter, QVBoxLayout, QWidget)

from app.steps.base import StepPage
from app.steps.mixed.controls import CalibrationBox, CamerasBox, CorrespondencesBox, FundamentalBox
from app.steps.mixed.presenter import MixedPresenter
from app.steps.mixed.texts import INLIER, OUTLIER, UNKNOWN
from core.matches import AUTO
from widgets.colors import ACCENT_RGB, STATUS_RGB
from widgets.epipolar_view import EpipolarPairView

STATUS_COLOURS = {UNKNOWN: ACCENT_RGB, INLIER: STATUS_RGB[AUTO], OUTLIER: (230, 60, 60)}
RIM_RGB = (150, 150, 160)
IMAGES = "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff)"
EMPTY_TEXT = ("Epipolar geometry of two different cameras — e.g. a para-catadioptric and a "
              "perspective view of one scene: load the two images (or open the demo pair), "
              "choose each camera's kind, then import, detect or click correspondences.")
HINT = ("Green: inlier · red: outlier · blue: not estimated yet · yellow: epipolar curve "
        "(solid + dashed: the two lines of a hyperbolic view's line pair) · magenta ×: "
        "epipoles · dashed blue circle: para horizon (radius r) of the recovered intrinsics.")


class MixedPage(StepPage):
    key = "mixed"
    title = "Mixed cameras"

    def __init__(self, ctx, parent=None):
        super().__init__(ctx, parent)
        self.presenter = MixedPresenter(ctx.state, ctx.runner, self)
        self.undo_stack = self.presenter.undo_stack  # joins the window's Edit ▸ Undo group
        self._build()
        self._connect_inputs()
        self._connect_presenter()
        extra = QPushButton("Load two images…")
        extra.clicked.connect(self.load_pair_dialog)
        self.empty.layout().insertWidget(3, extra, 0, Qt.AlignmentFlag.AlignHCenter)
        self._redraw()
        self.show_empty(EMPTY_TEXT, "Open the demo pair", self.open_demo_pair)

    # --- layout ------------------------------------------------------------------------------
    def _build(self) -> None:
        self.cameras, self.corr = CamerasBox(), CorrespondencesBox()
        self.fund, self.calib = FundamentalBox(), CalibrationBox()
        panel = QWidget()
        pl = QVBoxLayout(panel)
        pl.setContentsMargins(0, 0, 6, 0)
        for box in (self.cameras, self.corr, self.fund, self.calib):
            pl.addWidget(box)
        pl.addStretch(1)
        scroll = QScrollArea()
        scroll.setWidget(panel)
        scroll.setWidgetResizable(True)
        scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        scroll.setMinimumWidth(410)
        split = QSplitter(Qt.Orientation.Horizontal)
        split.addWidget(scroll)
        split.addWidget(self._build_pair_side())
        split.setStretchFactor(1, 1)
        split.setSizes([420, 1000])
        lay = QHBoxLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(split)
        for seq in ("Delete", "Backspace"):
            sc = QShortcut(QKeySequence(seq), self)
            sc.setContext(Qt.ShortcutContext.WidgetWithChildrenShortcut)
            sc.activated.connect(self.delete_selected)

    def _build_pair_side(self) -> QWidget:
        """The two images, the line on the last click, the F and calibration results."""
        right = QWidget()
        rl = QVBoxLayout(right)
        rl.setContentsMargins(6, 0, 0, 0)
        self.view = EpipolarPairView()
        rl.addWidget(self.view, 1)
        self.pick_label = QLabel("")
        rl.addWidget(self.pick_label)
        results = QHBoxLayout()
        self.f_label, self.cal_label = QLabel(""), QLabel("")
        for title, label in (("Fundamental matrix", self.f_label), ("Calibration", self.cal_label)):
            box = QGroupBox(title)
            bl = QVBoxLayout(box)
            label.setWordWrap(True)
            label.setAlignment(Qt.AlignmentFlag.AlignTop | Qt.AlignmentFlag.AlignLeft)
            label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
            label.setMinimumHeight(118)
            bl.addWidget(label)
            results.addWidget(box, 1)
        rl.addLayout(results)
        hint = QLabel(HINT)
        hint.setObjectName("hint")
        hint.setWordWrap(True)
        rl.addWidget(hint)
        return right

    def _connect_inputs(self) -> None:
        """User input goes to the presenter."""
        p, cam, corr, fund, cal = self.presenter, self.cameras, self.corr, self.fund, self.calib
        for side in (1, 2):
            cam.kind_box[side].currentIndexChanged.connect(lambda _i: p.set_kinds(*cam.kinds()))
            cam.load_btn[side].clicked.connect(lambda _c=False, s=side: self.load_image_dialog(s))
        cam.demo_btn.clicked.connect(self.open_demo_pair)
        corr.import_btn.clicked.connect(self.import_dialog)
        corr.export_btn.clicked.connect(self.export_dialog)
        corr.detect_btn.clicked.connect(self.detect)
        corr.sift_btn.clicked.connect(p.match_sift)
        corr.edit_radio.toggled.connect(lambda _on: p.set_pending(None))
        corr.delete_btn.clicked.connect(self.delete_selected)
        corr.undo_btn.clicked.connect(self.undo_stack.undo)
        corr.redo_btn.clicked.connect(self.undo_stack.redo)
        self.undo_stack.canUndoChanged.connect(corr.undo_btn.setEnabled)
        self.undo_stack.canRedoChanged.connect(corr.redo_btn.setEnabled)
        fund.ransac_box.toggled.connect(self._options_changed)
        fund.threshold.valueChanged.connect(self._options_changed)
        fund.run_control.run_clicked.connect(self.estimate_f)
        fund.run_control.bind(p.control)
        cal.homog_btn.clicked.connect(self.calibrate_from_homography)
        cal.centre_btn.clicked.connect(self.calibrate_from_centre)
        cal.one_f_btn.clicked.connect(self.calibrate_from_one_f)
        cal.focal_btn.clicked.connect(self.transfer_focal)
        self.view.image_clicked.connect(self._image_clicked)
        self.view.pair_selected.connect(p.select_pair)
        self.view.point_moved.connect(p.move_point)

    def _options_changed(self, *_value) -> None:
        self.presenter.set_options(self.fund.ransac_box.isChecked(), self.fund.threshold.value())

    def _connect_presenter(self) -> None:
        """The presenter's announcements redraw the page."""
        p = self.presenter
        p.changed.connect(self._redraw)
        p.changed.connect(self.status_changed)
        p.images_changed.connect(self._image_loaded)
        p.overlay_changed.connect(self._draw_overlays)
        p.picked.connect(self.pick_label.setText)
        p.calibrated.connect(self._show_calibration)
        p.inputs_suggested.connect(self._fill_inputs)
        p.busy_changed.connect(self._show_busy)
        p.cleared.connect(self._cleared)
        p.info.connect(self.ctx.info)
        p.failed.connect(self.ctx.error)

    # --- what the presenter holds ----------------------------------------------------------
    @property
    def pairs(self) -> np.ndarray:
        """The correspondences (N, 4) px ``u1,v1,u2,v2``."""
        return self.presenter.pairs

    @property
    def estimate(self):
        """The last ``core.epipolar.PairEstimate`` of the current kinds, or None."""
        return self.presenter.estimate

    def kinds(self) -> tuple[str, str]:
        return self.presenter.kinds

    def set_kinds(self, k1: str, k2: str) -> None:
        self.presenter.set_kinds(k1, k2)

    def busy(self) -> bool:
        return self.presenter.busy()

    # --- user actions ------------------------------------------------------------------------
    def open_demo_pair(self) -> bool:
        return self.presenter.open_demo()

    def load_image_dialog(self, side: int) -> None:
        path, _ = QFileDialog.getOpenFileName(self, f"Image {side}", "", IMAGES)
        if path:
            self.presenter.choose_image(side, path)

    def load_pair_dialog(self) -> None:
        paths, _ = QFileDialog.getOpenFileNames(self, "Two images (image 1, then image 2)", "",
                                                IMAGES)
        if paths:
            self.presenter.load_images(paths)

    def import_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Correspondences (u1,v1,u2,v2)", "",
                                              "CSV (*.csv)")
        if path:
            self.presenter.import_pairs(path)

    def export_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save correspondences", "pairs.csv",
                                              "CSV (*.csv)")
        if path:
            self.presenter.export_pairs(path)

    def detect(self) -> None:
        self.presenter.detect(self.corr.specs())

    def estimate_f(self) -> None:
        self.presenter.estimate_f()

    def delete_selected(self) -> None:
        index = self.view.selected
        if index is not None and 0 <= index < len(self.presenter.pairs):
            self.view.select(None)
        self.presenter.delete_pair(index)

    def show_curve(self, side: int, u: float, v: float) -> str | None:
        """Explore: draw the epipolar curve of (u, v) in image ``side`` in the other image."""
        if self.presenter.estimate is not None:
            self.view.select(None)
        return self.presenter.show_curve(side, u, v)

    def _image_clicked(self, side: int, u: float, v: float) -> None:
        if self.corr.edit_radio.isChecked():
            self.presenter.click_to_add(side, u, v)
        else:
            self.show_curve(side, u, v)

    def calibrate_from_homography(self) -> None:
        self.presenter.calibrate_from_homography(self.calib.plane_box.currentData())

    def calibrate_from_centre(self) -> None:
        self.presenter.calibrate_from_centre(self.calib.cx0.value(), self.calib.cy0.value())

    def calibrate_from_one_f(self) -> None:
        self.presenter.calibrate_from_one_f()

    def transfer_focal(self) -> None:
        self.presenter.transfer_focal(self.calib.para(), self.calib.principal())

    # --- drawing -------------------------------------------------------------------------------
    def _redraw(self) -> None:
        p = self.presenter
        self.cameras.show_kinds(p.kinds)
        text, ok = p.spec_line()
        self.cameras.spec_label.setText(text if ok else f"<span style='color:#ff7a6e'>{text}</span>")
        self.fund.estimate_btn.setEnabled(ok and not p.busy())
        self.calib.enable_for(p.kinds)
        for side in (1, 2):
            self.view.set_title(side, p.title(side))
        rgb = np.array([STATUS_COLOURS[int(s)] for s in p.status], np.uint8).reshape(-1, 3)
        self.view.set_correspondences(p.pairs[:, :2], p.pairs[:, 2:], rgb)
        self.corr.count_label.setText(p.count_line())
        self.calib.show_planes(p.plane_counts())
        self.f_label.setText(p.f_text())
        self._draw_overlays()

    def _draw_overlays(self) -> None:
        """Epipoles, the epipolar curves of the query or the selected pair, the pending
        click, the mirror rim and the recovered para horizon."""
        p, view = self.presenter, self.view
        for s in (1, 2):
            view.set_curves(s, [])
            view.set_epipoles(s, p.epipoles(s))
            view.clear_layer(s, "calibration")
        if p.query is not None and p.estimate is not None:
            view.set_query(p.query[0], p.query[1:])
        else:
            view.set_query(None)
        for side, curve in p.curves(view.selected):
            view.set_curves(side, curve.polylines, curve.kind, clip=p.rim(side))
        view.set_pending(*((p.pending[0], p.pending[1:]) if p.pending else (None,)))
        ps = p.para_side()
        if ps is not None and p.rim(ps) is not None:
            view.set_circle(ps, "calibration", *p.rim(ps), rgb=RIM_RGB, dashed=False)
        if ps is not None and p.para is not None:
            view.set_circle(ps, "calibration", (p.para.x0, p.para.y0), p.para.r)

    def _image_loaded(self, side: int) -> None:
        self.view.set_image(side, self.presenter.images[side - 1])
        self.show_content()
        self._redraw()

    def _show_calibration(self, text: str, refused: bool) -> None:
        colour = "#ff7a6e" if refused else "#e8eaee"
        self.cal_label.setText(f"<span style='color:{colour}'>{text}</span>" if text else "")

    def _fill_inputs(self, values: dict) -> None:
        self.calib.show_values(values)
        if values.get("targets"):
            self.corr.targets_edit.setText(", ".join(values["targets"]))
            self.corr.targets_edit.setCursorPosition(0)

    def _show_busy(self, busy: bool) -> None:
        self.corr.detect_btn.setEnabled(not busy)
        self.corr.sift_btn.setEnabled(not busy)
        self.fund.estimate_btn.setEnabled(not busy and self.presenter.spec_line()[1])

    def _cleared(self) -> None:
        self.view.set_images(None, None)
        self.cal_label.setText("")
        self.show_empty(EMPTY_TEXT, "Open the demo pair", self.open_demo_pair)

    # --- session -------------------------------------------------------------------------------
    def badge(self) -> str:
        return self.presenter.badge()

    def gui_state(self) -> dict:
        cal = self.calib
        return self.presenter.gui_state({
            "targets": self.corr.specs(), "centre": (cal.cx0.value(), cal.cy0.value()),
            "para": cal.para(), "principal": cal.principal()})

    def restore_gui_state(self, d: dict) -> None:
        self.presenter.restore_gui_state(d)
        ransac, threshold = self.presenter.ransac, self.presenter.threshold
        for w in (self.fund.ransac_box, self.fund.threshold):
            w.blockSignals(True)
        self.fund.ransac_box.setChecked(ransac)
        self.fund.threshold.setValue(threshold)
        for w in (self.fund.ransac_box, self.fund.threshold):
            w.blockSignals(False)
