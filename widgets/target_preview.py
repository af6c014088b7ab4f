"""A drawing of a calibration target from its layout (chessboard, ChArUco, circle grids).

    prev = TargetPreview()
    prev.set_target("chessboard", cols=9, rows=6)     # inner corners / circle counts

The drawing shows the pattern with its detected features (corners or circle
centres) marked, so the user sees what "9x6" means before running detection.
"""
from __future__ import annotations

from PySide6.QtCore import QPointF, QRectF, Qt
from PySide6.QtGui import QColor, QPainter, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget


class TargetPreview(QWidget):
    def __init__(self, parent=None):
        super().__init__(parent)
        self.kind, self.cols, self.rows = "chessboard", 9, 6
        self.caption = ""
        self.setMinimumSize(220, 170)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)

    def set_target(self, kind: str, cols: int, rows: int, caption: str = "") -> None:
        self.kind, self.cols, self.rows, self.caption = kind, max(1, cols), max(1, rows), caption
        self.update()

    def _cells(self) -> tuple[int, int]:
        """Squares (nx, ny) of the drawn board."""
        if self.kind == "chessboard":
            return self.cols + 1, self.rows + 1
        if self.kind == "charuco":
            return self.cols, self.rows
        return self.cols, self.rows

    def paintEvent(self, _ev):  # noqa: N802
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        p.fillRect(self.rect(), QColor(30, 32, 36))
        nx, ny = self._cells()
        margin, cap = 14, 22
        s = min((self.width() - 2 * margin) / (nx + 1), (self.height() - 2 * margin - cap) / (ny + 1))
        bw, bh = s * (nx + 1), s * (ny + 1)
        x0, y0 = (self.width() - bw) / 2, (self.height() - cap - bh) / 2
        p.fillRect(QRectF(x0, y0, bw, bh), QColor(245, 245, 240))
        ox, oy = x0 + s / 2, y0 + s / 2
        feat: list[QPointF] = []
        if self.kind in ("chessboard", "charuco"):
            for j in range(ny):
                for i in range(nx):
                    r = QRectF(ox + i * s, oy + j * s, s, s)
                    if (i + j) % 2 == 0:
                        p.fillRect(r, QColor(20, 20, 20))
                    elif self.kind == "charuco":
                        m = s * 0.2
                        p.fillRect(r.adjusted(m, m, -m, -m), QColor(20, 20, 20))
                        p.fillRect(r.adjusted(m * 2, m * 2, -m * 2.6, -m * 2.6), QColor(245, 245, 240))
            feat = [QPointF(ox + i * s, oy + j * s) for j in range(1, ny) for i in range(1, nx)]
        else:
            asym = self.kind == "acircles"
            rad = s * (0.22 if asym else 0.3)
            p.setBrush(QColor(20, 20, 20))
            p.setPen(Qt.PenStyle.NoPen)
            for j in range(self.rows):
                for i in range(self.cols):
                    cx = ox + (i + 0.5) * s * (nx / max(self.cols, 1)) + (s * 0.5 if asym and j % 2 else 0)
                    cy = oy + (j + 0.5) * s * (ny / max(self.rows, 1))
                    p.drawEllipse(QPointF(cx, cy), rad, rad)
                    feat.append(QPointF(cx, cy))
        p.setPen(QPen(QColor(255, 60, 60), 1.6))
        p.setBrush(Qt.BrushStyle.NoBrush)
        for q in feat:
            p.drawEllipse(q, 3, 3)
        if feat:
            p.setPen(QPen(QColor(80, 170, 255), 2.2))
            p.drawEllipse(feat[0], 6, 6)
        p.setPen(QColor(200, 204, 212))
        p.drawText(QRectF(0, self.height() - cap, self.width(), cap), Qt.AlignmentFlag.AlignCenter,
                   self.caption or f"{len(feat)} features · blue: point 0")
        p.end()
