"""Step 2 — Detection review: thumbnails by status, the image with its points, a loupe,
and every correction (move, delete, add, reject/restore, re-detect) as an undoable
``core.edits`` command on the session's QUndoStack."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence, QShortcut
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDialog, QDialogButtonBox, QFormLayout,
                               QHBoxLayout, QInputDialog, QLabel, QPushButton, QSplitter,
                               QToolButton, QVBoxLayout, QWidget)

from app import corelink
from app.images import ImageCache
from app.steps.base import StepPage
from app.undo import push_edit
from core.matches import EDITED, REJECTED, STATUS_NAMES
from widgets.colors import residual_rgb, status_rgb
from widgets.image_view import ImageView, Loupe
from widgets.thumbnails import FILTERS, ThumbItem, ThumbnailList

USABLE = ("ok", "partial")


def image_status(im) -> str:
    """The review status of an image: auto / edited / rejected / failed."""
    if im.detection not in USABLE and not len(im):
        return "failed"
    if im.status == REJECTED:
        return "rejected"
    if im.status == EDITED or (im.point_status == EDITED).any() or (im.point_status == REJECTED).any():
        return "edited"
    return "auto"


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
        self.current: str | None = None
        self.job = None
        lay = QHBoxLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        split = QSplitter()
        lay.addWidget(split)

        left = QWidget()
        ll = QVBoxLayout(left)
        ll.setContentsMargins(0, 0, 0, 0)
        self.filter = QComboBox()
        for f in FILTERS:
            self.filter.addItem(f"show: {f}", f)
        ll.addWidget(self.filter)
        self.thumbs = ThumbnailList()
        ll.addWidget(self.thumbs, 1)
        split.addWidget(left)

        center = QWidget()
        cl = QVBoxLayout(center)
        cl.setContentsMargins(0, 0, 0, 0)
        bar = QHBoxLayout()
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
        for w in (self.color_by, self.add_btn, self.delete_btn, self.reject_btn, self.redetect_btn):
            bar.addWidget(w)
        bar.addStretch(1)
        cl.addLayout(bar)
        self.view = ImageView()
        cl.addWidget(self.view, 1)
        self.edit_note = QLabel()
        self.edit_note.setObjectName("note")
        self.edit_note.setWordWrap(True)
        cl.addWidget(self.edit_note)
        split.addWidget(center)

        right = QWidget()
        rl = QVBoxLayout(right)
        rl.setContentsMargins(0, 0, 0, 0)
        rl.addWidget(QLabel("Loupe (follows the cursor)"))
        self.loupe = Loupe(radius_px=9)
        self.loupe.setMinimumSize(220, 220)
        rl.addWidget(self.loupe)
        self.info = QLabel()
        self.info.setWordWrap(True)
        self.info.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.info.setAlignment(Qt.AlignmentFlag.AlignTop)
        rl.addWidget(self.info, 1)
        keys = QLabel("<b>Keys</b>: ←/→ or P/N previous/next · A accept · R reject · "
                      "Del delete point · Ins add point · drag a point to move it · "
                      "Ctrl+Z / Ctrl+Shift+Z undo/redo")
        keys.setObjectName("hint")
        keys.setWordWrap(True)
        rl.addWidget(keys)
        split.addWidget(right)
        split.setSizes([300, 780, 260])

        self.filter.currentIndexChanged.connect(lambda: self.thumbs.set_filter(self.filter.currentData()))
        self.thumbs.current_changed.connect(self.show_image)
        self.color_by.currentIndexChanged.connect(lambda: self.redraw(keep_view=True))
        self.view.point_moved.connect(self.move_point)
        self.view.point_selected.connect(lambda _i: self._update_info())
        self.view.add_requested.connect(self._add_requested)
        self.view.hovered.connect(self.loupe.look_at)
        self.add_btn.toggled.connect(self._set_add_mode)
        self.delete_btn.clicked.connect(self.delete_selected)
        self.reject_btn.clicked.connect(self.toggle_reject)
        self.redetect_btn.clicked.connect(self.redetect_dialog)
        for seq, fn in (("Right", lambda: self.thumbs.step(1)), ("N", lambda: self.thumbs.step(1)),
                        ("Left", lambda: self.thumbs.step(-1)), ("P", lambda: self.thumbs.step(-1)),
                        ("A", self.restore_image), ("R", self.reject_image),
                        ("Delete", self.delete_selected), ("Backspace", self.delete_selected),
                        ("Insert", self.add_btn.toggle)):
            sc = QShortcut(QKeySequence(seq), self)
            sc.setContext(Qt.ShortcutContext.WidgetWithChildrenShortcut)
            sc.activated.connect(fn)
        ctx.state.reset.connect(self.refresh)
        ctx.state.matches_changed.connect(self._matches_changed)
        ctx.state.calibrations_changed.connect(lambda: self.redraw(keep_view=True))
        ctx.state.chosen_changed.connect(lambda _n: self.redraw(keep_view=True))
        self.refresh()

    # --- data ------------------------------------------------------------------------------
    def _thumb_item(self, im) -> ThumbItem:
        return ThumbItem(im.image_id, self.cache.thumb(im.path), im.detection,
                         int(im.active_mask.sum()), image_status(im))

    def refresh(self) -> None:
        ms = self.ctx.state.matches
        if not ms.images:
            msg = ("Run detection first (step Images & target): open images, choose the target, "
                   "then Detect." if self.ctx.state.image_paths else
                   "Open images and detect the target first (step Images & target).")
            self.show_empty(msg, "Go to Images & target", lambda: self.ctx.go_to("images"))
            self.current = None
            return
        self.show_content()
        self.thumbs.set_items([self._thumb_item(im) for im in ms.images.values()])
        why = corelink.missing("core.edits", "MovePoint", "Editing points")
        self.edit_note.setText(why or "")
        self.edit_note.setVisible(bool(why))
        if self.current not in ms.images:
            self.current = None
        self.show_image(self.thumbs.current_id() or ms.ids()[0])
        self.status_changed.emit()

    def _matches_changed(self, image_id: str) -> None:
        ms = self.ctx.state.matches
        if not image_id or image_id not in ms.images:
            self.refresh()
            return
        self.thumbs.update_item(self._thumb_item(ms[image_id]))
        if image_id == self.current:
            self.redraw(keep_view=True)
        self.status_changed.emit()

    def show_image(self, image_id: str) -> None:
        ms = self.ctx.state.matches
        if image_id not in ms.images:
            return
        changed = image_id != self.current
        self.current = image_id
        if self.thumbs.current_id() != image_id:
            self.thumbs.set_current(image_id)
        im = ms[image_id]
        img = self.cache.get(im.path)
        self.view.set_image(img)
        self.loupe.set_image(img)
        if changed:
            self.view.select_point(None)
        self.redraw(keep_view=True)

    def residuals(self, image_id: str) -> np.ndarray | None:
        """(N,) residual lengths px of this image under the model in use, or None."""
        _name, cal = self.ctx.state.chosen_calibration()
        if cal is None or image_id not in getattr(cal, "residuals_px", {}):
            return None
        r = np.asarray(cal.residuals_px[image_id], float)
        if len(r) != len(self.ctx.state.matches[image_id]):
            return None
        return np.linalg.norm(r, axis=1)

    def redraw(self, keep_view: bool = True) -> None:
        if self.current is None or self.current not in self.ctx.state.matches.images:
            return
        im = self.ctx.state.matches[self.current]
        rgb = status_rgb(im.point_status)
        res = self.residuals(im.image_id)
        if self.color_by.currentData() == "residual":
            if res is not None:
                rgb = residual_rgb(res)
                rgb[im.point_status == REJECTED] = status_rgb(np.array([REJECTED]))[0]
        editable = corelink.missing("core.edits", "MovePoint", "editing") is None
        self.view.set_points(im.pixels, rgb, editable=editable and im.status != REJECTED)
        self.loupe.set_points(im.pixels, rgb)
        self.reject_btn.setText("Restore image" if im.status == REJECTED else "Reject image")
        self._update_info()

    def _update_info(self) -> None:
        if self.current is None:
            return
        im = self.ctx.state.matches[self.current]
        q = im.quality or {}
        lines = [f"<b>{im.image_id}</b>", f"detection: {im.detection}" + (f" — {im.reason}" if im.reason else ""),
                 f"status: {STATUS_NAMES.get(im.status, im.status)}",
                 f"points: {int(im.active_mask.sum())} active of {len(im)}"]
        for key, label in (("coverage", "coverage"), ("sharpness_px", "edge width px"),
                           ("refine_rms_px", "refinement RMS px"), ("method", "method")):
            if key in q:
                v = q[key]
                lines.append(f"{label}: {v:.3f}" if isinstance(v, float) else f"{label}: {v}")
        res = self.residuals(im.image_id)
        if res is not None:
            ok = np.isfinite(res) & im.active_mask
            if ok.any():
                lines.append(f"residual RMS: {np.sqrt(np.mean(res[ok] ** 2)):.3f} px")
        sel = self.view.selected_point()
        if sel is not None and sel < len(im):
            u, v = im.pixels[sel]
            lines.append(f"<br><b>point {sel}</b>: target id {int(im.point_ids[sel])}, "
                         f"({u:.2f}, {v:.2f}) px, {STATUS_NAMES.get(int(im.point_status[sel]))}")
            X = im.points[sel]
            lines.append(f"target ({X[0]:g}, {X[1]:g}, {X[2]:g})")
            if res is not None and np.isfinite(res[sel]):
                lines.append(f"residual {res[sel]:.3f} px")
        self.info.setText("<br>".join(lines))

    # --- edits --------------------------------------------------------------------------------
    def _push(self, make) -> bool:
        """Build a core edit with ``make(edits_module)`` and push it; False if refused."""
        try:
            push_edit(self.ctx.state, make(corelink.edits()), self.current)
        except (corelink.Unavailable, ValueError, KeyError, IndexError) as e:
            self.ctx.error(str(e))
            return False
        return True

    def move_point(self, index: int, u: float, v: float) -> bool:
        if self.current is None:
            return False
        iid = self.current
        ok = self._push(lambda E: E.MovePoint(iid, index, (u, v)))
        if not ok:
            self.redraw()
        return ok

    def delete_selected(self) -> bool:
        sel = self.view.selected_point()
        if self.current is None or sel is None:
            self.ctx.info("select a point first (click it)")
            return False
        iid = self.current
        ok = self._push(lambda E: E.DeletePoint(iid, sel))
        if ok:
            self.view.select_point(None)
        return ok

    def _set_add_mode(self, on: bool) -> None:
        self.view.add_mode = on
        self.view.setCursor(Qt.CursorShape.CrossCursor if on else Qt.CursorShape.ArrowCursor)

    def missing_ids(self) -> list[int]:
        """Target point ids not present (or rejected) in the current image."""
        im = self.ctx.state.matches[self.current]
        try:
            target = corelink.parse_target(self.ctx.state.matches.target)
        except (corelink.Unavailable, ValueError):
            return []
        have = set(int(i) for i in im.point_ids[im.active_mask])
        return [int(i) for i in target.ids if int(i) not in have]

    def _add_requested(self, u: float, v: float) -> None:
        ids = self.missing_ids()
        if not ids:
            self.ctx.info("every target point is already in this image")
            return
        item, ok = QInputDialog.getItem(self, "Add point", f"Target point id at ({u:.1f}, {v:.1f})",
                                        [str(i) for i in ids], 0, False)
        if ok:
            self.add_point(u, v, int(item))

    def add_point(self, u: float, v: float, point_id: int) -> bool:
        if self.current is None:
            return False
        iid = self.current
        try:
            target = corelink.parse_target(self.ctx.state.matches.target)
            X = target.points_of([point_id])[0]
        except (corelink.Unavailable, ValueError, KeyError) as e:
            self.ctx.error(str(e))
            return False
        return self._push(lambda E: E.AddPoint(iid, (u, v), point_id, X))

    def reject_image(self) -> bool:
        if self.current is None or self.ctx.state.matches[self.current].status == REJECTED:
            return False
        iid = self.current
        return self._push(lambda E: E.RejectImage(iid))

    def restore_image(self) -> bool:
        if self.current is None or self.ctx.state.matches[self.current].status != REJECTED:
            return False
        iid = self.current
        return self._push(lambda E: E.RestoreImage(iid))

    def toggle_reject(self) -> None:
        if self.current is None:
            return
        if self.ctx.state.matches[self.current].status == REJECTED:
            self.restore_image()
        else:
            self.reject_image()

    def redetect_dialog(self) -> None:
        if self.current is None:
            return
        dlg = RedetectDialog(self.ctx.state.settings.get("detect_options", {}), self)
        if dlg.exec() == QDialog.DialogCode.Accepted:
            self.redetect(dlg.options())

    def redetect(self, options: dict):
        """Re-detect the current image in the background with ``options``; returns the job."""
        iid = self.current
        im = self.ctx.state.matches[iid]
        if not im.path:
            self.ctx.error(f"{iid} has no image file to detect in")
            return None
        try:
            target = corelink.parse_target(self.ctx.state.matches.target)
            opts = corelink.detect_options(options)
            corelink.edits()
        except (corelink.Unavailable, ValueError) as e:
            self.ctx.error(str(e))
            return None
        path = im.path

        def work(progress, cancel):
            progress(0, 1, f"re-detecting {iid}")
            return corelink.detect_image(path, target, opts, image_id=iid)

        def done(new_im):
            if new_im.detection not in USABLE:
                self.ctx.error(f"re-detection of {iid} found nothing: {new_im.reason or new_im.detection}")
                return
            if self.current != iid:
                self.show_image(iid)
            self._push(lambda E: E.RedetectImage(iid, new_im))
            self.ctx.info(f"{iid} re-detected: {len(new_im)} points")

        self.job = self.ctx.runner.start(f"Re-detecting {iid}", work, on_done=done,
                                         on_error=lambda m: self.ctx.error(f"re-detection failed: {m}"))
        return self.job

    def badge(self) -> str:
        ms = self.ctx.state.matches
        if not ms.images:
            return "nothing detected"
        ok = len(ms.accepted())
        return f"{ok}/{len(ms)} usable"

    def gui_state(self) -> dict:
        return {"image": self.current, "filter": self.filter.currentData(),
                "color_by": self.color_by.currentData()}

    def restore_gui_state(self, d: dict) -> None:
        for combo, key in ((self.filter, "filter"), (self.color_by, "color_by")):
            i = combo.findData(d.get(key))
            if i >= 0:
                combo.setCurrentIndex(i)
        if d.get("image") in self.ctx.state.matches.images:
            self.show_image(d["image"])
