"""A view to look around in: shows an image scaled to fit; dragging emits the motion.

    view = LookView()
    view.set_image(rgb)                           # (H, W, 3) or (H, W) uint8
    view.dragged.connect(lambda dx, dy: ...)      # fraction of the view width/height
    view.zoomed.connect(lambda steps: ...)        # wheel steps (+ = in)

``painted`` is emitted after a new image has been painted (used to measure latency).
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QColor, QPainter, QPixmap
from PySide6.QtWidgets import QSizePolicy, QWidget

from widgets.thumbnails import to_qimage


class LookView(QWidget):
    dragged = Signal(float, float)
    zoomed = Signal(int)
    painted = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setMinimumSize(320, 240)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setCursor(Qt.CursorShape.OpenHandCursor)
        self.pixmap: QPixmap | None = None
        self.message = ""
        self._last: QPointF | None = None
        self._fresh = False

    def set_image(self, img: np.ndarray | None) -> None:
        self.pixmap = None if img is None else QPixmap.fromImage(to_qimage(img))
        self._fresh = True
        self.update()

    def set_message(self, text: str) -> None:
        self.message = text
        self.update()

    def target_rect(self) -> QRectF:
        if self.pixmap is None:
            return QRectF(self.rect())
        pw, ph = self.pixmap.width(), self.pixmap.height()
        s = min(self.width() / pw, self.height() / ph)
        return QRectF((self.width() - pw * s) / 2, (self.height() - ph * s) / 2, pw * s, ph * s)

    def paintEvent(self, _ev):  # noqa: N802
        p = QPainter(self)
        p.fillRect(self.rect(), QColor(20, 21, 24))
        if self.pixmap is not None:
            p.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform)
            p.drawPixmap(self.target_rect(), self.pixmap, QRectF(self.pixmap.rect()))
        if self.message:
            p.setPen(QColor(220, 220, 225))
            p.drawText(QRectF(self.rect()).adjusted(10, 10, -10, -10),
                       Qt.AlignmentFlag.AlignBottom | Qt.AlignmentFlag.AlignLeft, self.message)
        p.end()
        if self._fresh:
            self._fresh = False
            self.painted.emit()

    def mousePressEvent(self, ev):  # noqa: N802
        if ev.button() == Qt.MouseButton.LeftButton:
            self._last = ev.position()
            self.setCursor(Qt.CursorShape.ClosedHandCursor)

    def mouseMoveEvent(self, ev):  # noqa: N802
        if self._last is None:
            return
        r = self.target_rect()
        d = ev.position() - self._last
        self._last = ev.position()
        self.dragged.emit(d.x() / max(r.width(), 1.0), d.y() / max(r.height(), 1.0))

    def mouseReleaseEvent(self, _ev):  # noqa: N802
        self._last = None
        self.setCursor(Qt.CursorShape.OpenHandCursor)

    def wheelEvent(self, ev):  # noqa: N802
        steps = int(np.sign(ev.angleDelta().y()))
        if steps:
            self.zoomed.emit(steps)
