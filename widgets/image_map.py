"""A map over the image area: a heat map of per-cell values with its colour legend, and
overlays (points, arrows with a scale bar, outlines, a note) in image pixels.

    m = ImageMap("projection uncertainty")
    m.set_map(values, u_edges, v_edges, "σ (px)")       # (ny, nx) cells, NaN = no value
    m.add_points(pixels, (90, 200, 255))                  # (N, 2) px
    m.add_arrows(centres, vectors, scale=40, legend="0.1 px mean residual")
    m.add_outline(polyline)                               # (K, 2) px, e.g. the calibrated area
    m.set_note("no observations near the corners: top-left")

Axes are u (right) and v (down) in px with the origin at the centre of the top-left
pixel; the view covers the whole sensor (``set_sensor``) so empty parts show as empty.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QLabel, QVBoxLayout, QWidget

BG = (30, 32, 36)
NOTE_STYLE = "color:#ffcf70; font-weight:bold"


class ImageMap(QWidget):
    """A titled image-area plot with a colour-mapped cell grid and overlays."""

    def __init__(self, title: str = "", cmap: str = "viridis", parent=None):
        super().__init__(parent)
        self.glw = pg.GraphicsLayoutWidget()
        self.glw.setBackground(BG)
        self.plot = self.glw.addPlot()
        self.plot.setMenuEnabled(False)
        self.plot.invertY(True)
        self.plot.setAspectLocked(True)
        self.plot.setLabel("bottom", "u (px)")
        self.plot.setLabel("left", "v (px)")
        for side in ("left", "bottom"):
            self.plot.getAxis(side).enableAutoSIPrefix(False)
        self.plot.setTitle(title, color="#c8ccd4", size="10pt")
        self.image = pg.ImageItem(axisOrder="row-major")
        self.plot.addItem(self.image)
        self.cmap = pg.colormap.get(cmap)
        self.bar = pg.ColorBarItem(values=(0, 1), colorMap=self.cmap, interactive=False, width=14)
        self.bar.axis.enableAutoSIPrefix(False)   # the legend reads in its unit, unscaled
        self.bar.setImageItem(self.image, insert_in=self.plot)
        self.note = QLabel()
        self.note.setWordWrap(True)
        self.note.setStyleSheet(NOTE_STYLE)
        self.note.hide()
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.glw, 1)
        lay.addWidget(self.note)
        self.overlays: list = []
        self.values = np.zeros((0, 0))
        self.unit = ""
        self.sensor: tuple[int, int] | None = None

    def set_title(self, text: str) -> None:
        self.plot.setTitle(text, color="#c8ccd4", size="10pt")

    def set_sensor(self, image_size) -> None:
        """Show the whole sensor (w, h) px, with its border drawn."""
        w, h = (int(x) for x in image_size)
        self.sensor = (w, h)
        self.plot.setRange(xRange=(-0.5, w - 0.5), yRange=(-0.5, h - 0.5), padding=0.02)
        border = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
        self.add_outline(border, rgb=(140, 145, 155), width=1)

    def clear(self) -> None:
        """Remove the heat map and every overlay."""
        for it in self.overlays:
            self.plot.removeItem(it)
        self.overlays = []
        self.image.clear()
        self.values = np.zeros((0, 0))
        self.set_note(None)

    def set_map(self, values, u_edges, v_edges, unit: str, vmax: float | None = None) -> None:
        """Cells (ny, nx) of ``values`` between evenly spaced edges (nx+1,), (ny+1,) px (the
        last may be cut short); NaN cells are
        transparent; the legend reads 0 … vmax (default: the 98th percentile) in ``unit``."""
        v = np.asarray(values, float)
        self.values, self.unit = v, unit
        fin = v[np.isfinite(v)]
        top = float(vmax) if vmax is not None else (float(np.percentile(fin, 98)) if fin.size else 1.0)
        top = top if np.isfinite(top) and top > 0 else 1.0
        self.image.setImage(v, autoLevels=False, levels=(0.0, top))   # NaN: transparent
        # an ImageItem's cells are uniform: the first cell's size for all (a last row or
        # column cut at the image border is drawn whole, past the sensor's edge)
        du, dv = float(u_edges[1] - u_edges[0]), float(v_edges[1] - v_edges[0])
        self.image.setRect(float(u_edges[0]), float(v_edges[0]), du * v.shape[1], dv * v.shape[0])
        self.bar.setLevels((0.0, top))
        self.bar.axis.setLabel(unit)

    def _add(self, item):
        self.plot.addItem(item)
        self.overlays.append(item)
        return item

    def add_points(self, pixels, rgb=(90, 200, 255), size: float = 3.0) -> None:
        p = np.asarray(pixels, float).reshape(-1, 2)
        self._add(pg.ScatterPlotItem(p[:, 0], p[:, 1], size=size, pen=None,
                                     brush=pg.mkBrush(*rgb, 170)))

    def add_outline(self, uv, rgb=(255, 255, 255), width: float = 2.0) -> None:
        """A closed polyline (K, 2) px."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        if len(uv):
            uv = np.vstack([uv, uv[:1]])
            self._add(pg.PlotCurveItem(uv[:, 0], uv[:, 1], pen=pg.mkPen(rgb, width=width)))

    def add_arrows(self, origins, vectors, scale: float, legend: str, length: float,
                   rgb=(255, 255, 255)) -> None:
        """Segments from ``origins`` (N, 2) along ``vectors`` × ``scale`` with a dot at the
        origin, and a scale bar of ``length`` vector units labelled ``legend``."""
        o = np.asarray(origins, float).reshape(-1, 2)
        v = np.asarray(vectors, float).reshape(-1, 2) * scale
        ok = np.isfinite(o).all(1) & np.isfinite(v).all(1)
        seg = np.empty((2 * ok.sum(), 2))
        seg[0::2], seg[1::2] = o[ok], o[ok] + v[ok]
        self._add(pg.PlotCurveItem(seg[:, 0], seg[:, 1], pen=pg.mkPen(rgb, width=2), connect="pairs"))
        self._add(pg.ScatterPlotItem(o[ok, 0], o[ok, 1], size=4, pen=None, brush=pg.mkBrush(*rgb)))
        if self.sensor is not None:
            w, h = self.sensor
            x0, y0 = 0.04 * w, 0.95 * h
            self._add(pg.PlotCurveItem([x0, x0 + length * scale], [y0, y0], pen=pg.mkPen(rgb, width=3)))
            label = pg.TextItem(legend, color=rgb, anchor=(0, 1), fill=pg.mkBrush(0, 0, 0, 170))
            label.setPos(x0, y0 - 0.01 * h)
            self._add(label)

    def set_note(self, text: str | None) -> None:
        """A warning line under the map (None: none)."""
        self.note.setText(text or "")
        self.note.setVisible(bool(text))
