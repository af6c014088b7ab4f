"""A horizontal colour bar with a scale: the legend of :func:`widgets.colors.residual_rgb`.

    bar = ColorBar()
    bar.set_range(0.8, "residual px")    # 0 … 0.8 px; values above are drawn red
    bar.labels()                         # ['0', '0.4', '≥ 0.8 px']
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QRect, Qt
from PySide6.QtGui import QColor, QPainter
from PySide6.QtWidgets import QWidget

from widgets.colors import residual_rgb


def _fmt(v: float) -> str:
    return f"{v:.3g}"


class ColorBar(QWidget):
    """The residual colour ramp from 0 to ``vmax`` with ticks at 0, vmax/2 and vmax."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.vmax = 1.0
        self.title = "residual px"
        self.setMinimumHeight(40)
        self.setMinimumWidth(240)

    def set_range(self, vmax: float, title: str = "residual px") -> None:
        self.vmax, self.title = float(vmax), title
        self.setToolTip(f"{title}: 0 (dark blue) … {_fmt(self.vmax)} px and above (red)")
        self.update()

    def labels(self) -> list[str]:
        """The tick labels, left to right."""
        return ["0", _fmt(self.vmax / 2), f"≥ {_fmt(self.vmax)} px"]

    def paintEvent(self, _ev):  # noqa: N802 (Qt override)
        p = QPainter(self)
        fm = p.fontMetrics()
        title_w = fm.horizontalAdvance(self.title) + 10
        x0, x1 = title_w, self.width() - 30
        top, bar_h = 4, 14
        p.setPen(QColor(220, 220, 225))
        p.drawText(QRect(0, top, title_w, bar_h), Qt.AlignmentFlag.AlignVCenter, self.title)
        n = max(x1 - x0, 2)
        rgb = residual_rgb(np.linspace(0.0, self.vmax, n), self.vmax)
        for k, c in enumerate(rgb):
            p.fillRect(x0 + k, top, 1, bar_h, QColor(int(c[0]), int(c[1]), int(c[2])))
        p.setPen(QColor(15, 15, 15))
        p.drawRect(x0, top, n, bar_h)
        p.setPen(QColor(220, 220, 225))
        for frac, text in zip((0.0, 0.5, 1.0), self.labels()):
            x = x0 + int(frac * (n - 1))
            p.drawLine(x, top + bar_h, x, top + bar_h + 4)
            w = fm.horizontalAdvance(text)
            left = min(max(x - w // 2, 0), self.width() - w)
            p.drawText(left, top + bar_h + 6 + fm.ascent(), text)
        p.end()
