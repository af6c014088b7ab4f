"""A list of image thumbnails with a status icon and a point count, filterable by status.

    lst = ThumbnailList()
    lst.set_items([ThumbItem("img0", thumb_rgb, "ok", 48, "auto"), ...])
    lst.set_filter("rejected")            # "all", one of the item statuses, or "flagged"
    lst.current_changed.connect(lambda image_id: ...)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QColor, QIcon, QImage, QPainter, QPixmap
from PySide6.QtWidgets import QListWidget, QListWidgetItem

STATUS_COLORS = {
    "auto": QColor(64, 200, 96), "edited": QColor(255, 176, 32),
    "rejected": QColor(230, 60, 60), "failed": QColor(140, 140, 150),
}
FILTERS = ("all", "auto", "edited", "rejected", "failed", "flagged")
#: what the filter box says for a filter (default: the filter's name)
FILTER_LABELS = {"flagged": "images with flagged points"}


@dataclass
class ThumbItem:
    """One image: id, thumbnail (h, w) or (h, w, 3) uint8, detector verdict, points, status,
    and its points flagged as residual outliers by the calibration in use."""

    image_id: str
    thumb: np.ndarray | None
    detection: str
    n_points: int
    status: str  # auto / edited / rejected / failed
    n_flagged: int = 0


def to_qimage(img: np.ndarray) -> QImage:
    """A deep-copied QImage of a (H, W) gray or (H, W, 3) RGB uint8 array."""
    a = np.ascontiguousarray(img)
    if a.ndim == 2:
        return QImage(a.data, a.shape[1], a.shape[0], a.strides[0], QImage.Format.Format_Grayscale8).copy()
    return QImage(a.data, a.shape[1], a.shape[0], a.strides[0], QImage.Format.Format_RGB888).copy()


def status_icon(status: str, size: int = 14) -> QIcon:
    pm = QPixmap(size, size)
    pm.fill(Qt.GlobalColor.transparent)
    p = QPainter(pm)
    p.setRenderHint(QPainter.RenderHint.Antialiasing)
    p.setBrush(STATUS_COLORS.get(status, QColor(140, 140, 150)))
    p.setPen(QColor(20, 20, 20))
    p.drawEllipse(1, 1, size - 2, size - 2)
    p.end()
    return QIcon(pm)


class ThumbnailList(QListWidget):
    """Thumbnails with a coloured status dot in the corner; emits ``current_changed(image_id)``."""

    current_changed = Signal(str)

    def __init__(self, thumb_size: QSize = QSize(120, 80), parent=None):
        super().__init__(parent)
        self.thumb_size = thumb_size
        self.setIconSize(thumb_size)
        self.setViewMode(QListWidget.ViewMode.ListMode)
        self.setUniformItemSizes(True)
        self.setSpacing(2)
        self.setWordWrap(True)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.filter = "all"
        self.items: dict[str, ThumbItem] = {}
        self._pixmaps: dict[str, QPixmap] = {}
        self.currentItemChanged.connect(self._current)

    def set_items(self, items: list[ThumbItem]) -> None:
        current = self.current_id()
        self.items = {it.image_id: it for it in items}
        self._rebuild(current)

    def update_item(self, item: ThumbItem) -> None:
        self.items[item.image_id] = item
        self._rebuild(self.current_id())

    def set_filter(self, status: str) -> None:
        self.filter = status
        self._rebuild(self.current_id())

    def visible_ids(self) -> list[str]:
        return [self.item(i).data(Qt.ItemDataRole.UserRole) for i in range(self.count())]

    def current_id(self) -> str | None:
        it = self.currentItem()
        return it.data(Qt.ItemDataRole.UserRole) if it else None

    def set_current(self, image_id: str) -> None:
        for i in range(self.count()):
            if self.item(i).data(Qt.ItemDataRole.UserRole) == image_id:
                self.setCurrentRow(i)
                return

    def step(self, delta: int) -> None:
        if self.count():
            self.setCurrentRow(min(max(self.currentRow() + delta, 0), self.count() - 1))

    def _icon(self, it: ThumbItem) -> QIcon:
        w, h = self.thumb_size.width(), self.thumb_size.height()
        pm = QPixmap(w, h)
        pm.fill(QColor(40, 42, 48))
        p = QPainter(pm)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        if it.thumb is not None:
            img = QPixmap.fromImage(to_qimage(it.thumb)).scaled(
                w, h, Qt.AspectRatioMode.KeepAspectRatio, Qt.TransformationMode.SmoothTransformation)
            p.drawPixmap((w - img.width()) // 2, (h - img.height()) // 2, img)
        if it.status == "rejected":
            p.fillRect(0, 0, w, h, QColor(120, 20, 20, 90))
        p.setBrush(STATUS_COLORS.get(it.status, QColor(140, 140, 150)))
        p.setPen(QColor(15, 15, 15))
        p.drawEllipse(w - 18, 4, 14, 14)
        p.end()
        return QIcon(pm)

    def _rebuild(self, keep: str | None) -> None:
        self.blockSignals(True)
        self.clear()
        for it in self.items.values():
            if not self._shown(it):
                continue
            text = f"{it.image_id}\n{it.n_points} points · {it.status}"
            if it.n_flagged:
                text += f" · {it.n_flagged} flagged"
            if it.detection not in ("ok", ""):
                text += f"\n{it.detection}"
            row = QListWidgetItem(self._icon(it), text)
            row.setData(Qt.ItemDataRole.UserRole, it.image_id)
            row.setToolTip(f"{it.image_id}: {it.detection}, {it.n_points} points, {it.status}")
            self.addItem(row)
        self.blockSignals(False)
        if keep is not None:
            self.set_current(keep)
        if self.currentItem() is None and self.count():
            self.setCurrentRow(0)
        elif keep != self.current_id():
            self._current(self.currentItem(), None)

    def _shown(self, it: ThumbItem) -> bool:
        if self.filter == "flagged":
            return it.n_flagged > 0
        return self.filter == "all" or it.status == self.filter

    def _current(self, item, _prev) -> None:
        if item is not None:
            self.current_changed.emit(item.data(Qt.ItemDataRole.UserRole))
