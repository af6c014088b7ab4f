"""An image view (pyqtgraph) with feature points drawn over it, for review and editing.

    view = ImageView()
    view.set_image(gray_or_rgb)                     # (H, W) or (H, W, 3) uint8
    view.set_points(pixels, rgb, editable=True)     # (N, 2) px, (N, 3) uint8
    view.point_moved.connect(lambda i, u, v: ...)   # a point was dragged to (u, v)

Coordinates are image pixels with the origin at the centre of the top-left pixel
(the image is placed at (-0.5, -0.5)), u right, v down. Zoom with the wheel, pan
with the right/middle button or by dragging the background; a :class:`Loupe`
beside the view magnifies the neighbourhood of the cursor for sub-pixel work.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtWidgets import QVBoxLayout, QWidget

from widgets.colors import FLAGGED_RGB, SELECTED_RGB, UNSTABLE_RGB

pg.setConfigOptions(antialias=True)


class PointsItem(pg.ScatterPlotItem):
    """Scatter of feature points; a point can be dragged with the left button."""

    def __init__(self, on_moved, on_selected):
        super().__init__(pxMode=True, size=9, hoverable=True)
        self._on_moved, self._on_selected = on_moved, on_selected
        self.xy = np.zeros((0, 2))
        self.rgb = np.zeros((0, 3), np.uint8)
        self.editable = False
        self.selected: int | None = None
        self.marked = np.zeros(0, bool)    # drawn apart: a square with an UNSTABLE_RGB ring
        self.flagged = np.zeros(0, bool)   # drawn apart: a thick FLAGGED_RGB ring
        self._drag: int | None = None
        self._offset = QPointF(0, 0)
        self.sigClicked.connect(self._clicked)

    def set_points(self, xy, rgb, editable: bool, marked=None, flagged=None) -> None:
        self.xy = np.asarray(xy, float).reshape(-1, 2).copy()
        self.rgb = np.asarray(rgb, np.uint8).reshape(-1, 3)
        n = len(self.xy)
        self.marked = np.zeros(n, bool) if marked is None else np.asarray(marked, bool).reshape(-1)
        self.flagged = np.zeros(n, bool) if flagged is None else np.asarray(flagged, bool).reshape(-1)
        self.editable = editable
        if self.selected is not None and self.selected >= len(self.xy):
            self.selected = None
        self._redraw()

    def select(self, index: int | None) -> None:
        self.selected = index
        self._redraw()

    def _redraw(self) -> None:
        pens, brushes, sizes, symbols = [], [], [], []
        for i, c in enumerate(self.rgb):
            sel, mark, flag = i == self.selected, bool(self.marked[i]), bool(self.flagged[i])
            edge = (SELECTED_RGB if sel else FLAGGED_RGB if flag else UNSTABLE_RGB if mark
                    else (15, 15, 15))
            pens.append(pg.mkPen(edge, width=3 if flag else 2.5 if sel or mark else 1))
            brushes.append(pg.mkBrush(*c, 220))
            sizes.append(15 if flag else 13 if sel or mark else 9)
            symbols.append("s" if mark else "o")
        self.setData(pos=self.xy, pen=pens, brush=brushes, size=sizes, symbol=symbols,
                     data=np.arange(len(self.xy)))

    def _clicked(self, _item, points, _ev) -> None:
        if len(points):
            idx = int(points[0].index())
            self.select(idx)
            self._on_selected(idx)

    def mouseDragEvent(self, ev):  # noqa: N802 (Qt override)
        if ev.button() != Qt.MouseButton.LeftButton or not self.editable:
            ev.ignore()
            return
        if ev.isStart():
            pts = self.pointsAt(ev.buttonDownPos())
            if len(pts) == 0:
                ev.ignore()
                return
            self._drag = int(pts[0].index())
            self._offset = pts[0].pos() - ev.buttonDownPos()
            self.select(self._drag)
            self._on_selected(self._drag)
        elif self._drag is None:
            ev.ignore()
            return
        p = ev.pos() + self._offset
        self.xy[self._drag] = (p.x(), p.y())
        self._redraw()
        if ev.isFinish():
            i, self._drag = self._drag, None
            self._on_moved(i, float(self.xy[i, 0]), float(self.xy[i, 1]))
        ev.accept()


class ImageCanvas(pg.GraphicsLayoutWidget):
    """A zoomable image with overlays: points, polylines and vectors."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setBackground((24, 26, 30))
        self.vb = self.addViewBox(lockAspect=True, invertY=True, enableMenu=False)
        self.image_item = pg.ImageItem(axisOrder="row-major")
        self.vb.addItem(self.image_item)
        self.lines: list = []  # PlotCurveItems and the scale bars' TextItems
        self.image_shape: tuple[int, int] | None = None

    def set_image(self, img: np.ndarray | None, keep_view: bool = False) -> None:
        if img is None:
            self.image_item.clear()
            self.image_shape = None
            return
        img = np.asarray(img)
        shape = img.shape[:2]
        self.image_item.setImage(img, autoLevels=False, levels=(0, 255))
        self.image_item.setRect(-0.5, -0.5, shape[1], shape[0])
        if not keep_view or self.image_shape != shape:
            self.vb.setRange(xRange=(-0.5, shape[1] - 0.5), yRange=(-0.5, shape[0] - 0.5), padding=0.02)
        self.image_shape = shape

    def clear_lines(self) -> None:
        """Remove the polylines, vectors and scale bars."""
        for item in self.lines:
            self.vb.removeItem(item)
        self.lines = []

    def add_polyline(self, uv: np.ndarray, rgb=(80, 170, 255), width: float = 2.0,
                     closed: bool = True, pairs: bool = False) -> None:
        """Draw a polyline (K, 2) (closed by default), or segments between row pairs."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        if len(uv) == 0:
            return
        if closed and not pairs:
            uv = np.vstack([uv, uv[:1]])
        finite = np.isfinite(uv).all(axis=1)
        connect = "pairs" if pairs else finite[:-1] & finite[1:]
        if not pairs:
            connect = np.append(connect, False)
        item = pg.PlotCurveItem(np.nan_to_num(uv[:, 0]), np.nan_to_num(uv[:, 1]),
                                pen=pg.mkPen(rgb, width=width), connect=connect)
        self.vb.addItem(item)
        self.lines.append(item)

    def add_vectors(self, origins: np.ndarray, vectors: np.ndarray, rgb=(255, 90, 60),
                    scale: float = 1.0, width: float = 1.5) -> None:
        """Draw arrows-as-segments from ``origins`` (N, 2) along ``vectors * scale`` (N, 2)."""
        o = np.asarray(origins, float).reshape(-1, 2)
        v = np.asarray(vectors, float).reshape(-1, 2) * scale
        ok = np.isfinite(o).all(1) & np.isfinite(v).all(1)
        seg = np.empty((2 * ok.sum(), 2))
        seg[0::2], seg[1::2] = o[ok], o[ok] + v[ok]
        self.add_polyline(seg, rgb=rgb, width=width, pairs=True)

    def add_arrows(self, origins: np.ndarray, vectors: np.ndarray, rgb=(255, 90, 60),
                   scale: float = 1.0, width: float = 1.5, head: float = 0.3) -> None:
        """:meth:`add_vectors` with an arrowhead (two barbs, ``head`` × the drawn length) on each."""
        o = np.asarray(origins, float).reshape(-1, 2)
        v = np.asarray(vectors, float).reshape(-1, 2) * scale
        self.add_vectors(o, v, rgb=rgb, width=width)
        ok = np.isfinite(o).all(1) & np.isfinite(v).all(1)
        tip, back = o[ok] + v[ok], -v[ok] * head
        barbs = []
        for ang in (0.45, -0.45):
            c, s_ = np.cos(ang), np.sin(ang)
            barbs.append(np.c_[back[:, 0] * c - back[:, 1] * s_, back[:, 0] * s_ + back[:, 1] * c])
        seg = np.empty((4 * len(tip), 2))
        seg[0::4], seg[1::4], seg[2::4], seg[3::4] = tip, tip + barbs[0], tip, tip + barbs[1]
        self.add_polyline(seg, rgb=rgb, width=width, pairs=True)

    def add_scale_bar(self, length: float, text: str, rgb=(255, 255, 255)) -> None:
        """A bar ``length`` image px long near the bottom-left corner of the image, labelled
        ``text`` (a legend for drawn vectors); removed with the other lines."""
        if self.image_shape is None:
            return
        h, w = self.image_shape
        x0, y0 = 0.04 * w, 0.94 * h
        self.add_polyline(np.array([[x0, y0], [x0 + length, y0]]), rgb=rgb, width=3, closed=False)
        for x in (x0, x0 + length):
            self.add_polyline(np.array([[x, y0 - 0.012 * h], [x, y0 + 0.012 * h]]), rgb=rgb,
                              width=2, closed=False)
        label = pg.TextItem(text, color=rgb, anchor=(0, 1), fill=pg.mkBrush(0, 0, 0, 150))
        label.setPos(x0, y0 - 0.015 * h)
        self.vb.addItem(label)
        self.lines.append(label)


class ImageView(ImageCanvas):
    """:class:`ImageCanvas` whose points can be selected, dragged and added.

    Signals: ``point_moved(index, u, v)``, ``point_selected(index)``,
    ``add_requested(u, v)`` (a click on the image while :attr:`add_mode` is on),
    ``hovered(u, v)``.
    """

    point_moved = Signal(int, float, float)
    point_selected = Signal(int)
    add_requested = Signal(float, float)
    hovered = Signal(float, float)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.points = PointsItem(self.point_moved.emit, self.point_selected.emit)
        self.vb.addItem(self.points)
        self.add_mode = False
        self.scene().sigMouseMoved.connect(self._moved)
        self.scene().sigMouseClicked.connect(self._clicked)

    def set_points(self, pixels, rgb, editable: bool = True, marked=None, flagged=None) -> None:
        """marked: (N,) bool points drawn as squares (the Review's unstable corners);
        flagged: (N,) bool points drawn with a thick red ring (residual outliers)."""
        self.points.set_points(pixels, rgb, editable, marked, flagged)

    def center_on(self, u: float, v: float) -> None:
        """Pan (keeping the zoom) so that pixel (u, v) is in the middle of the view."""
        (x0, x1), (y0, y1) = self.vb.viewRange()
        hw, hh = (x1 - x0) / 2, (y1 - y0) / 2
        self.vb.setRange(xRange=(u - hw, u + hw), yRange=(v - hh, v + hh), padding=0)

    def select_point(self, index: int | None) -> None:
        self.points.select(index)

    def selected_point(self) -> int | None:
        return self.points.selected

    def _moved(self, scene_pos) -> None:
        p = self.vb.mapSceneToView(scene_pos)
        self.hovered.emit(p.x(), p.y())

    def _clicked(self, ev) -> None:
        if not self.add_mode or ev.button() != Qt.MouseButton.LeftButton or ev.isAccepted():
            return
        p = self.vb.mapSceneToView(ev.scenePos())
        if self.image_shape is None:
            return
        h, w = self.image_shape
        if -0.5 <= p.x() <= w - 0.5 and -0.5 <= p.y() <= h - 0.5:
            self.add_requested.emit(p.x(), p.y())


class Loupe(QWidget):
    """A magnifier: the same image and points, zoomed around one pixel, with a crosshair."""

    def __init__(self, radius_px: float = 10.0, parent=None):
        super().__init__(parent)
        self.radius = radius_px
        self.canvas = ImageCanvas(self)
        self.canvas.vb.setMouseEnabled(False, False)
        self.points = pg.ScatterPlotItem(pxMode=True, size=11)
        self.canvas.vb.addItem(self.points)
        pen = pg.mkPen((255, 255, 255, 160), width=1, style=Qt.PenStyle.DashLine)
        self.hline = pg.InfiniteLine(angle=0, pen=pen)
        self.vline = pg.InfiniteLine(angle=90, pen=pen)
        self.canvas.vb.addItem(self.hline)
        self.canvas.vb.addItem(self.vline)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.addWidget(self.canvas)
        self.center = (0.0, 0.0)

    def set_image(self, img) -> None:
        self.canvas.set_image(img)
        self.look_at(*self.center)

    def set_points(self, pixels, rgb) -> None:
        rgb = np.asarray(rgb, np.uint8).reshape(-1, 3)
        self.points.setData(pos=np.asarray(pixels, float).reshape(-1, 2),
                            brush=[pg.mkBrush(*c, 200) for c in rgb],
                            pen=pg.mkPen((10, 10, 10), width=1))

    def look_at(self, u: float, v: float) -> None:
        self.center = (u, v)
        r = self.radius
        self.canvas.vb.setRange(xRange=(u - r, u + r), yRange=(v - r, v + r), padding=0)
        self.hline.setPos(v)
        self.vline.setPos(u)
