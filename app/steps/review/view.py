"""Step 2 — Detection review: thumbnails by status, the image with its points, a loupe,
and every correction (move, delete, add, reject/restore, re-detect) as an undoable
``core.edits`` command on the session's QUndoStack — made by the
:class:`ReviewPresenter`; this page draws and forwards the clicks and keys."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence, QPixmap, QShortcut
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDialog, QDialogButtonBox, QFormLayout,
                               QFrame, QHBoxLayout, QInputDialog, QLabel, QPushButton,
                               QScrollArea, QSplitter, QTabWidget, QToolButton)

from app.images import ImageCache
from app.steps.base import StepPage, column, fill, row
from app.steps.coverage import detections_coverage
from app.steps.coverage_view import CoveragePanel
from app.steps.review.presenter import PREVIEW_FOV, ReviewPresenter, image_status
from core.matches import REJECTED
from widgets.colorbar import ColorBar
from widgets.colors import residual_rgb, residual_vmax, status_rgb
from widgets.image_view import ImageView, Loupe
from widgets.thumbnails import FILTER_LABELS, FILTERS, ThumbItem, ThumbnailList, to_qimage

KEYS = ("<b>Keys</b>: ←/→ or P/N previous/next · A accept · R reject · "
        "F / Shift+F next / previous flagged point · "
        "Del delete point · Ins add point · drag a point to move it · "
        "Ctrl+Z / Ctrl+Shift+Z undo/redo<br>Magenta squares: corners whose refinement "
        "was unstable, left out of calibration until moved<br>"
        "<span style='color:#ff5050'>Red rings</span>: residual outliers flagged by the "
        "calibration of the model in use, left out of its final fit")


class RedetectDialog(QDialog):
    """Other detector settings for one image."""

    def __init__(self, options: dict, parent=None):
        super().__init__(parent)
        self.setWindowTitle("Re-detect this image")
        form = QFormLayout(self)
        self.fallbacks = QCheckBox("classic detector, upscaling and rectified views")
        self.fallbacks.setChecked(bool(options.get("fallbacks", True)))
        self.mirrored = QCheckBox("the optics mirror the image")
        self.mirrored.setChecked(bool(options.get("mirrored", False)))
        form.addRow("Fallbacks", self.fallbacks)
        form.addRow("Mirror", self.mirrored)
        bb = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        bb.accepted.connect(self.accept)
        bb.rejected.connect(self.reject)
        form.addRow(bb)

    def options(self) -> dict:
        f = self.fallbacks.isChecked()
        return {"fallbacks": f, "rectify": f, "mirrored": self.mirrored.isChecked()}


class ReviewPage(StepPage):
    key = "review"
    title = "Detection review"

    def __init__(self, ctx, cache: ImageCache, parent=None):
        super().__init__(ctx, parent)
        self.cache = cache
        self.presenter = ReviewPresenter(ctx, self)
        split = QSplitter()
        fill(QHBoxLayout(self.content), split, margins=False)
        self.filter = QComboBox()
        for f in FILTERS:
            self.filter.addItem(f"show: {FILTER_LABELS.get(f, f)}", f)
        self.thumbs = ThumbnailList()
        split.addWidget(column(self.filter, (self.thumbs, 1))[0])
        split.addWidget(self._build_center())
        self.loupe = Loupe(radius_px=9)
        self.loupe.setMinimumSize(220, 220)
        self.info = QLabel()
        self.info.setWordWrap(True)
        self.info.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.info.setAlignment(Qt.AlignmentFlag.AlignTop)
        keys = QLabel(KEYS)
        keys.setObjectName("hint")
        keys.setWordWrap(True)
        info_scroll = QScrollArea()   # the description grows with flagged points and models
        info_scroll.setWidgetResizable(True)
        info_scroll.setFrameShape(QFrame.Shape.NoFrame)
        info_scroll.setWidget(self.info)
        self.undistort = QCheckBox("Undistorted preview (model in use)")
        self.undistort.setToolTip(f"the image on show through the model in use: a "
                                  f"{PREVIEW_FOV:g}° pinhole view straight ahead")
        self.preview = QLabel()
        self.preview.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.preview.setMinimumSize(240, 180)
        self.preview.setWordWrap(True)
        self.preview.hide()
        split.addWidget(column(QLabel("Loupe (follows the cursor)"), self.loupe, self.undistort,
                               self.preview,
                               (info_scroll, 1), keys)[0])
        split.setSizes([300, 780, 260])
        self._connect()
        self.refresh()

    def _build_center(self):
        self.color_by = QComboBox()
        self.color_by.addItem("colour by status", "status")
        self.color_by.addItem("colour by residual", "residual")
        self.add_btn = QToolButton()
        self.add_btn.setText("Add point")
        self.add_btn.setCheckable(True)
        self.add_btn.setToolTip("Click on the image to add a target point (Insert)")
        self.delete_btn = QPushButton("Delete point")
        self.delete_btn.setToolTip("Delete the selected point (Del)")
        self.reject_btn = QPushButton("Reject image")
        self.reject_btn.setToolTip("Reject (R) / restore (A) this image")
        self.redetect_btn = QPushButton("Re-detect…")
        self.next_flagged_btn = QPushButton("Next flagged")
        self.next_flagged_btn.setToolTip("Select the next residual outlier of this image (F; "
                                         "Shift+F: the previous one)")
        self.view = ImageView()
        self.colorbar = ColorBar()
        self.colorbar.setVisible(False)
        bar = row(self.color_by, self.add_btn, self.delete_btn, self.reject_btn, self.redetect_btn,
                  self.next_flagged_btn, None)
        self.center = QTabWidget()
        self.center.addTab(column((self.view, 1), self.colorbar)[0], "Image")
        self.coverage = CoveragePanel()
        self.center.addTab(self.coverage, "Coverage (all images)")
        self.center.currentChanged.connect(lambda _i: self.draw_coverage())
        self.coverage.cell.valueChanged.connect(self.draw_coverage)
        return column(bar, (self.center, 1))[0]

    def draw_coverage(self) -> None:
        """Every accepted detection over the sensor with the model in use's calibrated area
        (drawn while on show)."""
        if self.center.currentWidget() is self.coverage:
            st = self.ctx.state
            self.coverage.show_coverage(detections_coverage(st.matches, st.chosen_calibration()[1],
                                                            self.coverage.cell.value()))

    def _connect(self) -> None:
        p, st = self.presenter, self.ctx.state
        self.filter.currentIndexChanged.connect(lambda: self.thumbs.set_filter(self.filter.currentData()))
        self.thumbs.current_changed.connect(self.show_image)
        self.color_by.currentIndexChanged.connect(lambda: self.redraw(keep_view=True))
        self.view.point_moved.connect(self.move_point)
        self.view.point_selected.connect(lambda _i: self._update_info())
        self.view.add_requested.connect(self._add_requested)
        self.view.hovered.connect(self.loupe.look_at)
        self.add_btn.toggled.connect(self._set_add_mode)
        self.delete_btn.clicked.connect(self.delete_selected)
        self.reject_btn.clicked.connect(p.toggle_reject)
        self.redetect_btn.clicked.connect(self.redetect_dialog)
        self.next_flagged_btn.clicked.connect(lambda: self.step_flagged(1))
        for seq, fn in (("Right", lambda: self.thumbs.step(1)), ("N", lambda: self.thumbs.step(1)),
                        ("Left", lambda: self.thumbs.step(-1)), ("P", lambda: self.thumbs.step(-1)),
                        ("A", self.restore_image), ("R", self.reject_image),
                        ("Delete", self.delete_selected), ("Backspace", self.delete_selected),
                        ("Insert", self.add_btn.toggle), ("F", lambda: self.step_flagged(1)),
                        ("Shift+F", lambda: self.step_flagged(-1))):
            sc = QShortcut(QKeySequence(seq), self)
            sc.setContext(Qt.ShortcutContext.WidgetWithChildrenShortcut)
            sc.activated.connect(fn)
        p.image_requested.connect(self.show_image)
        p.preview_ready.connect(self._show_preview)
        self.undistort.toggled.connect(lambda _on: self.update_preview())
        st.reset.connect(self.refresh)
        st.matches_changed.connect(self._matches_changed)
        st.calibrations_changed.connect(self._calibration_changed)
        st.chosen_changed.connect(lambda _n: self._calibration_changed())

    # --- drawing ---------------------------------------------------------------------------
    def _thumb_item(self, im) -> ThumbItem:
        return ThumbItem(im.image_id, self.cache.thumb(im.path), im.detection,
                         int(im.active_mask.sum()), image_status(im),
                         int(self.presenter.flagged(im).sum()))

    def _calibration_changed(self) -> None:
        """The flagged points follow the model in use: recount them, redraw."""
        ms = self.ctx.state.matches
        if ms.images and self.showing_content():
            self.thumbs.set_items([self._thumb_item(im) for im in ms.images.values()])
        self.redraw(keep_view=True)
        self.update_preview()
        self.draw_coverage()
        self.status_changed.emit()

    def update_preview(self) -> None:
        """Ask for the undistorted preview of the image on show (when ticked)."""
        self.preview.setVisible(self.undistort.isChecked())
        im = self.presenter.image()
        if not self.undistort.isChecked() or im is None:
            return
        why = self.presenter.request_preview(self.cache.get(im.path) if im.path else None)
        if why:
            self.preview.setPixmap(QPixmap())
            self.preview.setText(why)
        else:
            self.preview.setToolTip(f"{im.image_id} undistorted under "
                                    f"{self.ctx.state.chosen or 'the model in use'}")

    def _show_preview(self, image_id: str, rgb) -> None:
        if image_id != self.presenter.current or not self.undistort.isChecked():
            return
        pm = QPixmap.fromImage(to_qimage(rgb))
        self.preview.setPixmap(pm.scaled(self.preview.width(), self.preview.height(),
                                         Qt.AspectRatioMode.KeepAspectRatio,
                                         Qt.TransformationMode.SmoothTransformation))

    def refresh(self) -> None:
        ms = self.ctx.state.matches
        if not ms.images:
            msg = ("Run detection first (step Images & target): open images, choose the target, "
                   "then Detect." if self.ctx.state.image_paths else
                   "Open images and detect the target first (step Images & target).")
            self.show_empty(msg, "Go to Images & target", lambda: self.ctx.go_to("images"))
            self.presenter.set_current(None)
            return
        self.show_content()
        self.thumbs.set_items([self._thumb_item(im) for im in ms.images.values()])
        if self.presenter.current not in ms.images:
            self.presenter.set_current(None)
        self.show_image(self.thumbs.current_id() or ms.ids()[0])
        self.draw_coverage()
        self.status_changed.emit()

    def _matches_changed(self, image_id: str) -> None:
        ms = self.ctx.state.matches
        if not image_id or image_id not in ms.images:
            self.refresh()
            return
        self.thumbs.update_item(self._thumb_item(ms[image_id]))
        self.draw_coverage()
        if image_id == self.presenter.current:
            self.redraw(keep_view=True)
        self.status_changed.emit()

    def show_image(self, image_id: str) -> None:
        if image_id not in self.ctx.state.matches.images:
            return
        changed = self.presenter.set_current(image_id)
        if self.thumbs.current_id() != image_id:
            self.thumbs.set_current(image_id)
        img = self.cache.get(self.presenter.image().path)
        # keep the zoom for sub-pixel work: the view resets only to a new image size (a drag or
        # an undo rebuilds the thumbnails, which shows the same image again)
        self.view.set_image(img, keep_view=True)
        self.loupe.set_image(img)
        if changed:
            self.view.select_point(None)
            self.update_preview()
        self.redraw(keep_view=True)

    def redraw(self, keep_view: bool = True) -> None:
        im = self.presenter.image()
        if im is None:
            return
        rgb = status_rgb(im.point_status)
        res = self.presenter.residuals(im.image_id)
        by_residual = self.color_by.currentData() == "residual" and res is not None
        if by_residual:
            vmax = residual_vmax(res)
            rgb = residual_rgb(res, vmax)
            rgb[im.point_status == REJECTED] = status_rgb(np.array([REJECTED]))[0]
            self.colorbar.set_range(vmax, "residual px")
        self.colorbar.setVisible(by_residual)
        flagged = self.presenter.flagged(im)
        self.view.set_points(im.pixels, rgb, editable=im.status != REJECTED,
                             marked=self.presenter.unstable(im), flagged=flagged)
        self.next_flagged_btn.setEnabled(bool(flagged.any()))
        self.next_flagged_btn.setText(f"Next flagged ({int(flagged.sum())})" if flagged.any()
                                      else "Next flagged")
        self.loupe.set_points(im.pixels, rgb)
        self.reject_btn.setText("Restore image" if im.status == REJECTED else "Reject image")
        self._update_info()

    def _update_info(self) -> None:
        if self.presenter.image() is not None:
            img = self.cache.get(self.presenter.image().path)
            self.info.setText("<br>".join(self.presenter.describe(self.view.selected_point(), img)))

    # --- input -----------------------------------------------------------------------------
    def step_flagged(self, step: int = 1) -> int | None:
        """Select (and centre the view on) the next (``step`` -1: previous) flagged point of
        the image on show; its index, or None when it has none."""
        i = self.presenter.next_flagged(self.view.selected_point(), step)
        if i is None:
            if self.presenter.current is not None:
                self.ctx.info("no flagged points in this image (show: images with flagged points)")
            return None
        u, v = self.presenter.image().pixels[i]
        self.view.select_point(i)
        self.view.center_on(float(u), float(v))
        self.loupe.look_at(float(u), float(v))
        self._update_info()
        return i

    def move_point(self, index: int, u: float, v: float) -> bool:
        ok = self.presenter.move_point(index, u, v)
        if not ok and self.presenter.current is not None:
            self.redraw()
        return ok

    def delete_selected(self) -> bool:
        sel = self.view.selected_point()
        if self.presenter.current is None or sel is None:
            self.ctx.info("select a point first (click it)")
            return False
        ok = self.presenter.delete_point(sel)
        if ok:
            self.view.select_point(None)
        return ok

    def _set_add_mode(self, on: bool) -> None:
        self.view.add_mode = on
        self.view.setCursor(Qt.CursorShape.CrossCursor if on else Qt.CursorShape.ArrowCursor)

    def _add_requested(self, u: float, v: float) -> None:
        ids = self.presenter.missing_ids()
        if not ids:
            self.ctx.info("every target point is already in this image")
            return
        item, ok = QInputDialog.getItem(self, "Add point", f"Target point id at ({u:.1f}, {v:.1f})",
                                        [str(i) for i in ids], 0, False)
        if ok:
            self.presenter.add_point(u, v, int(item))

    def reject_image(self) -> bool:
        return self.presenter.reject_image()

    def restore_image(self) -> bool:
        return self.presenter.restore_image()

    def redetect_dialog(self) -> None:
        if self.presenter.current is None:
            return
        dlg = RedetectDialog(self.ctx.state.settings.get("detect_options", {}), self)
        if dlg.exec() == QDialog.DialogCode.Accepted:
            self.presenter.redetect(dlg.options())

    def badge(self) -> str:
        return self.presenter.badge()

    def gui_state(self) -> dict:
        return {"image": self.presenter.current, "filter": self.filter.currentData(),
                "color_by": self.color_by.currentData()}

    def restore_gui_state(self, d: dict) -> None:
        for combo, key in ((self.filter, "filter"), (self.color_by, "color_by")):
            i = combo.findData(d.get(key))
            if i >= 0:
                combo.setCurrentIndex(i)
        if d.get("image") in self.ctx.state.matches.images:
            self.show_image(d["image"])
