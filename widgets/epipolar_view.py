"""Two images side by side with their correspondences and epipolar curves drawn over them.

    view = EpipolarPairView()
    view.set_images(img1, img2)                         # (H, W[, 3]) uint8 each
    view.set_correspondences(px1, px2, rgb)             # (N, 2), (N, 2) px, (N, 3) uint8
    view.set_curves(2, polylines, kind="circle",        # in image 2: list of (K, 2) px,
                    clip=((400, 300), 360))             # the parts inside a disc only
    view.set_epipoles(1, pts)                           # (k, 2) px
    view.image_clicked.connect(lambda side, u, v: ...)  # a click on an image, not on a point

Image 1 is on the left, image 2 on the right; ``side`` is 1 or 2. Both views are
:class:`widgets.image_view.ImageView` (pixels with the origin at the centre of the
top-left pixel, v down): wheel to zoom, drag the background to pan, drag a point to
move it. Selecting point i in either image selects the pair i in both. Overlay
layers ("curves", "epipoles", "query", "pending", "calibration") are replaced as a
whole by the setters; they never touch the correspondences.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtWidgets import QLabel, QSplitter, QVBoxLayout, QWidget

from widgets.image_view import ImageView

CURVE_RGB = (255, 210, 60)       # epipolar curves
EPIPOLE_RGB = (255, 90, 200)     # epipoles
QUERY_RGB = (80, 220, 255)       # the clicked point whose curve is drawn
PENDING_RGB = (255, 255, 255)    # first click of a pair being added
CALIB_RGB = (120, 200, 255)      # horizon circle, image centre


def clip_to_disc(polylines, centre, radius: float) -> list[np.ndarray]:
    """The runs (K, 2) px of each polyline whose vertices lie inside a disc (centre (2,) px,
    radius px); runs of fewer than two vertices are dropped."""
    out = []
    for P in polylines:
        P = np.asarray(P, float).reshape(-1, 2)
        inside = np.hypot(P[:, 0] - centre[0], P[:, 1] - centre[1]) <= radius
        edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
        out += [P[a:b] for a, b in zip(edges[::2], edges[1::2]) if b - a >= 2]
    return out


class EpipolarPairView(QWidget):
    """Side-by-side pair view. Signals:

    ``image_clicked(side, u, v)``: a left click on image ``side`` away from the points;
    ``pair_selected(index)``: pair ``index`` (−1: none) was selected by a click;
    ``point_moved(side, index, u, v)``: the point of pair ``index`` in image ``side``
    was dragged to (u, v).
    """

    image_clicked = Signal(int, float, float)
    pair_selected = Signal(int)
    point_moved = Signal(int, int, float, float)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.views: dict[int, ImageView] = {}
        self.titles: dict[int, QLabel] = {}
        self.layers: dict[tuple[int, str], list] = {}
        self.px = {1: np.zeros((0, 2)), 2: np.zeros((0, 2))}
        self.selected: int | None = None
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        split = QSplitter(Qt.Orientation.Horizontal)
        for side in (1, 2):
            box = QWidget()
            bl = QVBoxLayout(box)
            bl.setContentsMargins(0, 0, 0, 0)
            title = QLabel(f"Image {side}")
            title.setObjectName("hint")
            bl.addWidget(title)
            view = ImageView()
            view.add_mode = True  # background clicks are reported; the page decides what they do
            view.add_requested.connect(lambda u, v, s=side: self.image_clicked.emit(s, u, v))
            view.point_selected.connect(self._selected)
            view.point_moved.connect(lambda i, u, v, s=side: self._moved(s, i, u, v))
            bl.addWidget(view, 1)
            split.addWidget(box)
            self.views[side], self.titles[side] = view, title
        lay.addWidget(split, 1)
        self.split = split

    # --- content ---------------------------------------------------------------------------
    def set_images(self, img1, img2) -> None:
        self.views[1].set_image(img1)
        self.views[2].set_image(img2)

    def set_image(self, side: int, img) -> None:
        self.views[side].set_image(img)

    def image_size(self, side: int) -> tuple[int, int] | None:
        """(width, height) of image ``side``, None when it has none."""
        s = self.views[side].image_shape
        return None if s is None else (int(s[1]), int(s[0]))

    def set_title(self, side: int, text: str) -> None:
        self.titles[side].setText(text)

    def set_correspondences(self, px1, px2, rgb, editable: bool = True) -> None:
        """Pairs (N, 2) + (N, 2) px coloured (N, 3) uint8 (the same colour in both images)."""
        self.px[1] = np.asarray(px1, float).reshape(-1, 2)
        self.px[2] = np.asarray(px2, float).reshape(-1, 2)
        rgb = np.asarray(rgb, np.uint8).reshape(-1, 3)
        for side in (1, 2):
            self.views[side].set_points(self.px[side], rgb, editable)
        if self.selected is not None and self.selected >= len(self.px[1]):
            self.selected = None
        self.select(self.selected)

    def select(self, index: int | None) -> None:
        self.selected = index
        for v in self.views.values():
            v.select_point(index)

    # --- overlays --------------------------------------------------------------------------
    def clear_layer(self, side: int, layer: str) -> None:
        for item in self.layers.pop((side, layer), []):
            self.views[side].vb.removeItem(item)

    def _add(self, side: int, layer: str, item) -> None:
        self.views[side].vb.addItem(item)
        self.layers.setdefault((side, layer), []).append(item)

    def layer_polylines(self, side: int, layer: str) -> list[np.ndarray]:
        """The polylines (K, 2) drawn in a layer (for tests and exports)."""
        out = []
        for item in self.layers.get((side, layer), []):
            if isinstance(item, pg.PlotCurveItem):
                x, y = item.getData()
                out.append(np.column_stack([x, y]))
        return out

    def add_polyline(self, side: int, layer: str, uv, rgb, width: float = 2.0,
                     dashed: bool = False) -> None:
        """Add a polyline (K, 2) px (NaN rows break it) to a layer of image ``side``."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        if len(uv) < 2:
            return
        finite = np.isfinite(uv).all(axis=1)
        connect = np.append(finite[:-1] & finite[1:], False)
        pen = pg.mkPen(rgb, width=width,
                       style=Qt.PenStyle.DashLine if dashed else Qt.PenStyle.SolidLine)
        item = pg.PlotCurveItem(np.nan_to_num(uv[:, 0]), np.nan_to_num(uv[:, 1]), pen=pen,
                                connect=connect)
        item.setZValue(5)
        self._add(side, layer, item)

    def add_markers(self, side: int, layer: str, uv, rgb, symbol: str = "x",
                    size: float = 14) -> None:
        uv = np.asarray(uv, float).reshape(-1, 2)
        uv = uv[np.isfinite(uv).all(axis=1)]
        if not len(uv):
            return
        item = pg.ScatterPlotItem(pos=uv, symbol=symbol, size=size, pxMode=True,
                                  pen=pg.mkPen((15, 15, 15), width=1), brush=pg.mkBrush(*rgb, 230))
        item.setZValue(20)
        self._add(side, layer, item)

    def set_curves(self, side: int, polylines, kind: str = "line", clip=None) -> None:
        """Epipolar curve(s) in image ``side``: a list of (K, 2) polylines; for a line pair
        (kind "line_pair", [B] eq. 31: forward and backward line) the second is dashed.
        clip: ((u, v) centre, radius) px of a disc (a para image's mirror rim) outside
        which the curves are not drawn, or None."""
        self.clear_layer(side, "curves")
        if clip is not None:
            polylines = clip_to_disc(polylines, *clip)
        for k, P in enumerate(polylines):
            self.add_polyline(side, "curves", P, CURVE_RGB, width=2.2,
                              dashed=(kind == "line_pair" and k > 0))

    def set_epipoles(self, side: int, pts) -> None:
        self.clear_layer(side, "epipoles")
        self.add_markers(side, "epipoles", pts, EPIPOLE_RGB, symbol="x", size=16)

    def set_query(self, side: int | None, uv=None) -> None:
        """Mark the clicked point whose epipolar curve is drawn (None: no query)."""
        for s in (1, 2):
            self.clear_layer(s, "query")
        if side is not None and uv is not None:
            self.add_markers(side, "query", [uv], QUERY_RGB, symbol="star", size=18)

    def set_pending(self, side: int | None, uv=None) -> None:
        """Mark the first click of a pair being added (None: nothing pending)."""
        for s in (1, 2):
            self.clear_layer(s, "pending")
        if side is not None and uv is not None:
            self.add_markers(side, "pending", [uv], PENDING_RGB, symbol="+", size=20)

    def set_circle(self, side: int, layer: str, centre, radius: float, rgb=CALIB_RGB,
                   dashed: bool = True, n: int = 361) -> None:
        """Add a circle (e.g. the para horizon, radius r around (x0, y0)) and its centre."""
        t = np.linspace(0, 2 * np.pi, n)
        c = np.asarray(centre, float)
        self.add_polyline(side, layer, np.column_stack([c[0] + radius * np.cos(t),
                                                        c[1] + radius * np.sin(t)]), rgb,
                          width=1.6, dashed=dashed)
        self.add_markers(side, layer, [c], rgb, symbol="+", size=16)

    # --- interaction -----------------------------------------------------------------------
    def _selected(self, index: int) -> None:
        self.select(index)
        self.pair_selected.emit(index)

    def _moved(self, side: int, index: int, u: float, v: float) -> None:
        self.px[side][index] = (u, v)
        self.point_moved.emit(side, index, u, v)

    def scene_pos(self, side: int, u: float, v: float) -> QPointF:
        """Widget coordinates (of the view's viewport) of image pixel (u, v) in ``side``."""
        view = self.views[side]
        return view.mapFromScene(view.vb.mapViewToScene(QPointF(u, v)))


__all__ = ["EpipolarPairView", "clip_to_disc", "CURVE_RGB", "EPIPOLE_RGB", "QUERY_RGB"]
