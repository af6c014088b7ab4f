"""Small pyqtgraph plots: per-grid residual bars, singular-value spectrum, residual
histogram, a cross-validation curve and a matrix (overlap) view.

All take plain arrays and draw; none computes anything beyond binning for display.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt

BG = (30, 32, 36)


class _Plot(pg.PlotWidget):
    """A dark plot with a small title, axis labels and horizontal grid lines."""

    def __init__(self, title: str, left: str, bottom: str | None = None, parent=None):
        super().__init__(parent=parent, background=BG)
        self.setTitle(title, color="#c8ccd4", size="10pt")
        self.setLabel("left", left)
        if bottom is not None:
            self.setLabel("bottom", bottom)
        self.showGrid(x=False, y=True, alpha=0.25)
        self.setMenuEnabled(False)
        for side in ("left", "bottom"):  # the labels carry their units: no "(x0.001)" rescaling
            self.getAxis(side).enableAutoSIPrefix(False)
        self.message = ""

    def show_message(self, text: str) -> None:
        """An empty plot: no axes, ``text`` in the middle (instead of empty −0.5…0.5 axes)."""
        self.reset()
        self.message = text
        self.message_item = _message(self.getPlotItem(), text)

    def reset(self) -> None:
        """Remove every item, the message too, and show the axes again (``clear`` is the
        plot item's own, bound on the instance by pg.PlotWidget)."""
        self.getPlotItem().clear()
        self.getPlotItem().enableAutoRange()  # a message fixed the range at 0…1
        self.message = ""
        for side in ("left", "bottom"):
            self.getPlotItem().showAxis(side)


def _message(plot: pg.PlotItem, text: str) -> pg.TextItem:
    """Hide ``plot``'s axes and put ``text`` at the centre of a fixed 0…1 view."""
    for side in ("left", "bottom"):
        plot.hideAxis(side)
    item = pg.TextItem(text, color="#8a909c", anchor=(0.5, 0.5))
    plot.addItem(item)
    item.setPos(0.5, 0.5)
    plot.setRange(xRange=(0, 1), yRange=(0, 1), padding=0)
    return item


def tick_step(n: int, most: int) -> int:
    """Every how many of ``n`` category labels to write so that at most ``most`` show."""
    return max(1, -(-n // most))


class BarPlot(_Plot):
    """Bars with category labels (per-grid residuals); one bar may be highlighted."""

    def __init__(self, title: str = "", ylabel: str = "RMS (px)", parent=None):
        super().__init__(title, ylabel, parent=parent)
        self.values = np.zeros(0)
        self.labels: list[str] = []

    def set_bars(self, labels: list[str], values, highlight: set[int] = frozenset(),
                 rgb=(80, 170, 255), highlight_rgb=(255, 176, 32)) -> None:
        self.reset()
        self.labels, self.values = list(labels), np.asarray(values, float)
        x = np.arange(len(self.values))
        brushes = [pg.mkBrush(*(highlight_rgb if i in highlight else rgb)) for i in x]
        self.addItem(pg.BarGraphItem(x=x, height=np.nan_to_num(self.values), width=0.7,
                                     brushes=brushes, pen=pg.mkPen(None)))
        ax = self.getAxis("bottom")
        step = tick_step(len(labels), max(2, int(self.width() / 70)))  # ~70 px per label
        ax.setTicks([[(i, labels[i]) for i in range(0, len(labels), step)]])
        if len(x):
            self.setXRange(-0.6, len(x) - 0.4, padding=0)
            top = np.nanmax(self.values) if np.isfinite(self.values).any() else 1.0
            self.setYRange(0, max(top, 1e-6) * 1.15, padding=0)


class SpectrumPlot(_Plot):
    """Singular values (log10 of σ/σ₁, largest first), the null-space part in red."""

    def __init__(self, parent=None):
        super().__init__("singular values of the linear system", "log₁₀ σ / σ₁", "index", parent)

    def set_values(self, sv, nullity: int = 0) -> None:
        self.reset()
        s = np.sort(np.abs(np.asarray(sv, float)))[::-1]
        if len(s) == 0 or not np.isfinite(s[0]) or s[0] <= 0:
            return
        rel = np.log10(np.maximum(s / s[0], 1e-17))
        x = np.arange(1, len(rel) + 1)
        self.plot(x, rel, pen=pg.mkPen((80, 170, 255), width=2), symbol="o", symbolSize=6,
                  symbolBrush=(80, 170, 255))
        if nullity > 0:
            self.plot(x[-nullity:], rel[-nullity:], pen=None, symbol="o", symbolSize=10,
                      symbolBrush=(230, 60, 60))
        self.getAxis("bottom").setTicks([[(int(i), str(int(i))) for i in x[::max(1, len(x) // 10)]]])


class HistogramPlot(_Plot):
    """Histogram of residual norms (px) with the RMS marked."""

    def __init__(self, parent=None):
        super().__init__("residuals", "observations", "residual (px)", parent)

    def set_values(self, values, bins: int = 40) -> None:
        self.reset()
        v = np.asarray(values, float)
        v = v[np.isfinite(v)]
        if len(v) == 0:
            return
        hi = max(float(np.percentile(v, 99.5)), 1e-6)
        counts, edges = np.histogram(np.clip(v, 0, hi), bins=bins, range=(0, hi))
        self.plot(edges, counts, stepMode="center", fillLevel=0,
                  brush=(80, 170, 255, 150), pen=pg.mkPen((80, 170, 255)))
        rms = float(np.sqrt(np.mean(v ** 2)))
        self.addItem(pg.InfiniteLine(rms, angle=90, pen=pg.mkPen((255, 176, 32), width=2),
                                     label=f"RMS {rms:.3f}", labelOpts={"color": "#ffb020"}))


class CurvePlot(_Plot):
    """A score against a model size (the smooth model's inner CV RMS against its knots),
    the chosen size marked."""

    def __init__(self, title: str = "", left: str = "", bottom: str = "", parent=None):
        super().__init__(title, left, bottom, parent)

    def set_curve(self, x, y, chosen=None) -> None:
        self.reset()
        x, y = np.asarray(x, float), np.asarray(y, float)
        if len(x) == 0:
            return
        self.plot(x, y, pen=pg.mkPen((80, 170, 255), width=2), symbol="o", symbolSize=7,
                  symbolBrush=(80, 170, 255))
        if chosen is not None and chosen in x:
            yc = float(y[list(x).index(chosen)])
            self.plot([chosen], [yc], pen=None, symbol="o", symbolSize=13,
                      symbolBrush=(255, 176, 32))
            self.addItem(pg.InfiniteLine(chosen, angle=90, pen=pg.mkPen((255, 176, 32), width=1),
                                         label=f"chosen {chosen:g}", labelOpts={"color": "#ffb020"}))
        self.getAxis("bottom").setTicks([[(float(v), f"{v:g}") for v in x]])


class MatrixView(pg.GraphicsLayoutWidget):
    """A square matrix as a heat map with row/column labels (grid overlap)."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setBackground(BG)
        self.plot = self.addPlot()
        self.plot.setMenuEnabled(False)
        self.plot.invertY(True)
        self.plot.setAspectLocked(True)
        self.plot.setTitle("grid overlap |B_i ∩ B_j|", color="#c8ccd4", size="10pt")
        self.img = pg.ImageItem(axisOrder="row-major")
        self.img.setColorMap(pg.colormap.get("viridis"))
        self.plot.addItem(self.img)
        self.marks: list = []
        self.matrix = np.zeros((0, 0))
        self.message = ""

    def show_message(self, text: str) -> None:
        """No matrix: ``text`` in the middle, no axes."""
        self.set_matrix(np.zeros((0, 0)), [])
        self.message = text
        self.marks.append(_message(self.plot, text))

    def set_matrix(self, m, labels: list[str], mark: int | None = None) -> None:
        """``labels``: one per row; with many rows only every few are written, and the
        left axis shows the labels only while they fit (else the row numbers)."""
        self.matrix = m = np.asarray(m, float)
        self.message = ""
        for it in self.marks:
            self.plot.removeItem(it)
        self.marks = []
        for side in ("left", "bottom"):
            self.plot.showAxis(side)
        if m.size == 0:
            self.img.clear()
            return
        vmax = np.nanmax(m) if np.isfinite(m).any() else 1.0
        self.img.setImage(np.nan_to_num(m), levels=(0, max(vmax, 1e-9)))
        self.img.setRect(-0.5, -0.5, m.shape[1], m.shape[0])
        step = tick_step(len(labels), max(2, int(self.height() / 22)))  # ~22 px per text row
        names = len(labels) <= 12
        self.plot.getAxis("left").setTicks([[(i, f"{i + 1}  {labels[i]}" if names else str(i + 1))
                                             for i in range(0, len(labels), step)]])
        across = tick_step(len(labels), max(2, int(self.width() / 34)))  # ~34 px per number
        self.plot.getAxis("bottom").setTicks([[(i, str(i + 1)) for i in range(0, len(labels), across)]])
        if mark is not None and 0 <= mark < len(m):
            pen = pg.mkPen((255, 176, 32), width=2)
            for rect in ((mark - 0.5, -0.5, 1, len(m)), (-0.5, mark - 0.5, len(m), 1)):
                r = pg.QtWidgets.QGraphicsRectItem(*rect)
                r.setPen(pen)
                r.setBrush(pg.mkBrush(None))
                self.plot.addItem(r)
                self.marks.append(r)
        self.plot.setRange(xRange=(-0.5, m.shape[1] - 0.5), yRange=(-0.5, m.shape[0] - 0.5))
        self.plot.getViewBox().setMouseEnabled(False, False)
        self.plot.hideButtons()
        self.img.setToolTip("rows/columns: grids; colour: shared image area")
        self.setCursor(Qt.CursorShape.ArrowCursor)
