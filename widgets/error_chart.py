"""Per-image reprojection error bars with click-through and a draggable rejection threshold.

    chart = ErrorChart()
    chart.set_errors(["img0", "img1"], [0.21, 0.95], excluded={"img2"})
    chart.bar_clicked.connect(open_image)             # image id of the clicked bar
    chart.threshold_changed.connect(lambda px: ...)   # the dashed line was dragged
    chart.above()                                     # ids over the threshold, worst first

Bars over the threshold are drawn red; images that are rejected (excluded) grey.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Signal

from widgets.plots import BarPlot, tick_step

NORMAL, OVER, EXCLUDED = (80, 170, 255), (235, 80, 70), (110, 114, 122)


class ErrorChart(BarPlot):
    """Signals: ``bar_clicked(image_id)``, ``threshold_changed(px)``."""

    bar_clicked = Signal(str)
    threshold_changed = Signal(float)

    def __init__(self, parent=None):
        super().__init__("reprojection RMS per image (flagged outliers left out)", "RMS (px)",
                         parent=parent)
        self.setLabel("bottom", "image")
        self.ids: list[str] = []
        self.excluded: set[str] = set()
        self.threshold = float("inf")
        self.line = pg.InfiniteLine(angle=0, movable=True, pen=pg.mkPen((255, 176, 32), width=2,
                                                                        style=pg.QtCore.Qt.PenStyle.DashLine))
        self.line.sigPositionChangeFinished.connect(lambda ln: self.set_threshold(float(ln.value())))
        self.scene().sigMouseClicked.connect(self._clicked)

    def set_errors(self, ids, rms, excluded=frozenset(), threshold: float | None = None) -> None:
        """Bars of ``rms`` px per image ``ids``; the threshold line at ``threshold`` px
        (default: where it was, or 1.5 × the median when never set)."""
        self.ids, self.excluded = list(ids), set(excluded)
        values = np.asarray(rms, float)
        if threshold is None and not np.isfinite(self.threshold):
            fin = values[np.isfinite(values)]
            threshold = 1.5 * float(np.median(fin)) if fin.size else 1.0
        self.set_bars(self.ids, values)
        if threshold is not None:
            self.threshold = float(threshold)
        self._recolour()
        self.addItem(self.line)
        self.line.setValue(self.threshold)
        self._label_threshold()
        self._fit_range()

    def resizeEvent(self, ev):  # noqa: N802 (Qt override): as many labels as now fit
        super().resizeEvent(ev)
        if getattr(self, "labels", None):   # resized during construction too
            step = tick_step(len(self.labels), max(2, int(self.width() / 70)))
            self.getAxis("bottom").setTicks([[(i, self.labels[i]) for i in range(0, len(self.labels), step)]])

    def _fit_range(self) -> None:
        """Bars and the threshold line both in view."""
        fin = self.values[np.isfinite(self.values)]
        top = max(float(fin.max()) if fin.size else 0.0, self.threshold if np.isfinite(self.threshold) else 0.0)
        self.setYRange(0, max(top, 1e-6) * 1.15, padding=0)

    def _recolour(self) -> None:
        colours = [EXCLUDED if i in self.excluded else OVER if v > self.threshold else NORMAL
                   for i, v in zip(self.ids, np.nan_to_num(self.values))]
        for item in self.getPlotItem().items:
            if isinstance(item, pg.BarGraphItem):
                item.setOpts(brushes=[pg.mkBrush(*c) for c in colours])

    def _label_threshold(self) -> None:
        n = len(self.above())
        self.setTitle(f"reprojection RMS per image (flagged outliers left out) — threshold "
                      f"{self.threshold:.3f} px: {n} image{'s' if n != 1 else ''} above",
                      color="#c8ccd4", size="10pt")

    def set_threshold(self, px: float) -> None:
        self.threshold = max(float(px), 0.0)
        self.line.setValue(self.threshold)
        self._recolour()
        self._label_threshold()
        self._fit_range()
        self.threshold_changed.emit(self.threshold)

    def above(self) -> list[str]:
        """Ids of the images (not excluded) over the threshold, worst first."""
        over = [(v, i) for i, v in zip(self.ids, self.values)
                if i not in self.excluded and np.isfinite(v) and v > self.threshold]
        return [i for _v, i in sorted(over, reverse=True)]

    def bar_at(self, x: float) -> str | None:
        """The image id of the bar at view x, or None."""
        k = int(round(x))
        return self.ids[k] if 0 <= k < len(self.ids) and abs(x - k) <= 0.4 else None

    def bar_position(self, image_id: str):
        """The widget position (QPoint) of the middle of ``image_id``'s bar."""
        k = self.ids.index(image_id)
        y = float(np.nan_to_num(self.values[k])) / 2
        vb = self.getPlotItem().getViewBox()
        return self.mapFromScene(vb.mapViewToScene(pg.QtCore.QPointF(k, y)))

    def _clicked(self, ev) -> None:
        vb = self.getPlotItem().getViewBox()
        if not vb.sceneBoundingRect().contains(ev.scenePos()):
            return
        iid = self.bar_at(vb.mapSceneToView(ev.scenePos()).x())
        if iid is not None:
            self.bar_clicked.emit(iid)
