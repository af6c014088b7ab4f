"""A view of one motion's flow curves over a frame of its sequence, for editing them.

    ed = FlowEditor()
    ed.set_image(frame)                          # (H, W) or (H, W, 3) uint8, or None
    ed.set_flow(flow)                            # a core.selfcal.flow_curves.MotionFlow
    ed.curve_selected.connect(lambda c, k: ...)  # curve c, its pixel k (−1, −1: none)
    ed.centre_moved.connect(lambda u, v: ...)    # the centre pixel was dragged there
    ed.merge_requested.connect(lambda a, b: ...) # shift-click: curve a then curve b
    ed.delete_requested.connect(lambda c: ...)   # the Delete key on a selected curve
    ed.set_draw_mode(True); ed.stroke_drawn.connect(lambda pts: ...)   # (n, 2) px

It draws each curve as a polyline through its pixels (hop chains with a dot at every
hop pixel, closed curves in green, edited ones in orange, the selected one thick and
blue), the fitted forms dashed, and the centre pixel as a draggable target. It never
changes the flow: every edit is a signal for its owner. Pixels are (u, v), origin at
the centre of the top-left pixel.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QRectF, Qt, Signal

from core.selfcal.flow_curves import MotionFlow
from core.selfcal.flow_fit import fit_points
from widgets.colors import SELECTED_RGB
from widgets.image_view import ImageCanvas

CHAIN_RGB = (90, 200, 255)
CLOSED_RGB = (110, 235, 120)
EDITED_RGB = (255, 170, 40)
FIT_RGB = (255, 230, 90)
PICK_SCREEN_PX = 10.0
LINE_EXTENT_PX = 2000.0   # a fitted line is drawn this far either side of its point


def _joined(polys) -> tuple[np.ndarray, np.ndarray]:
    """One (x, y) array of several polylines and the matching ``connect`` mask."""
    polys = [np.asarray(p, float).reshape(-1, 2) for p in polys if len(p)]
    if not polys:
        return np.zeros((0, 2)), np.zeros(0, bool)
    xy = np.vstack(polys)
    connect = np.concatenate([np.r_[np.ones(len(p) - 1, bool), False] for p in polys])
    return xy, connect


class _DrawLayer(pg.GraphicsObject):
    """A transparent layer over the image that turns a left-button drag into a stroke
    while ``active`` (else the drag pans the view as usual)."""

    def __init__(self, on_stroke, on_point):
        super().__init__()
        self.active = False
        self.rect = QRectF()
        self._on_stroke, self._on_point = on_stroke, on_point
        self._points: list[tuple[float, float]] = []

    def boundingRect(self):  # noqa: N802 (Qt override)
        return self.rect

    def paint(self, *_args):
        pass

    def mouseDragEvent(self, ev):  # noqa: N802 (Qt override)
        if not self.active or ev.button() != Qt.MouseButton.LeftButton:
            ev.ignore()
            return
        ev.accept()
        if ev.isStart():
            d = ev.buttonDownPos()
            self._points = [(d.x(), d.y())]
        p = ev.pos()
        self._points.append((p.x(), p.y()))
        self._on_point(np.array(self._points))
        if ev.isFinish():
            self._on_stroke(np.array(self._points))


class FlowEditor(ImageCanvas):
    """The flow curves of one motion over an image; selection, centre drag, strokes."""

    curve_selected = Signal(int, int)
    centre_moved = Signal(float, float)
    merge_requested = Signal(int, int)
    delete_requested = Signal(int)
    stroke_drawn = Signal(object)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.flow: MotionFlow | None = None
        self.selected, self.selected_pixel = -1, -1
        self.chains = pg.PlotCurveItem(pen=pg.mkPen(CHAIN_RGB, width=1.4))
        self.closed_curves = pg.PlotCurveItem(pen=pg.mkPen(CLOSED_RGB, width=1.6))
        self.edited = pg.PlotCurveItem(pen=pg.mkPen(EDITED_RGB, width=1.8))
        self.fits = pg.PlotCurveItem(pen=pg.mkPen(FIT_RGB, width=1.2, style=Qt.PenStyle.DashLine))
        self.hops = pg.ScatterPlotItem(size=4, pen=None, brush=pg.mkBrush(*CHAIN_RGB, 200))
        self.highlight = pg.PlotDataItem(pen=pg.mkPen(SELECTED_RGB, width=4), symbol="o",
                                         symbolSize=7, symbolBrush=SELECTED_RGB, symbolPen=None)
        self.pixel_mark = pg.ScatterPlotItem(size=14, symbol="x", pen=pg.mkPen("w", width=2))
        self.stroke = pg.PlotCurveItem(pen=pg.mkPen((255, 80, 200), width=2.5))
        self.centre = pg.TargetItem(movable=True, size=18, pen=pg.mkPen((255, 210, 60), width=2))
        self.centre.hide()
        self.layer = _DrawLayer(self.stroke_drawn.emit, lambda p: self.stroke.setData(p[:, 0], p[:, 1]))
        for item in (self.fits, self.chains, self.closed_curves, self.edited, self.hops, self.highlight,
                     self.pixel_mark, self.stroke, self.layer, self.centre):
            self.vb.addItem(item)
        self.centre.sigPositionChangeFinished.connect(self._centre_dragged)
        self.scene().sigMouseClicked.connect(self._clicked)
        self._fitted = True     # the view shows the whole image (until the user zooms or pans)
        self.vb.sigRangeChangedManually.connect(lambda *_: setattr(self, "_fitted", False))
        self.vb.sigResized.connect(self._refit)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)

    # --- content ----------------------------------------------------------------------
    def set_image(self, img, keep_view: bool = False) -> None:
        old = self.image_shape
        super().set_image(img, keep_view)
        if not keep_view or self.image_shape != old:
            self._fitted = True
        if self.image_shape is not None:
            h, w = self.image_shape
            self.layer.prepareGeometryChange()
            self.layer.rect = QRectF(-0.5, -0.5, w, h)

    def _refit(self, *_args) -> None:
        """After a resize: the whole image again, unless the user zoomed or panned."""
        if self._fitted and self.image_shape is not None:
            h, w = self.image_shape
            self.vb.setRange(xRange=(-0.5, w - 0.5), yRange=(-0.5, h - 0.5), padding=0.02)

    def set_flow(self, flow: MotionFlow | None) -> None:
        """Draw ``flow`` (None: nothing); the selection is kept while it still exists."""
        self.flow = flow
        curves = flow.curves if flow is not None else ()
        groups = {"chains": [], "closed_curves": [], "edited": []}
        for c in curves:
            px = np.vstack([c.pixels, c.pixels[:1]]) if c.closed else c.pixels
            groups["edited" if c.edited else "closed_curves" if c.closed else "chains"].append(px)
        for name, polys in groups.items():
            xy, connect = _joined(polys)
            getattr(self, name).setData(xy[:, 0], xy[:, 1], connect=connect)
        xy, connect = _joined([fit_points(c.fit, 240, extent=LINE_EXTENT_PX)
                               for c in curves if c.fit is not None])
        self.fits.setData(xy[:, 0], xy[:, 1], connect=connect)
        hops = [c.pixels for c in curves if c.hops]
        hp = np.vstack(hops) if hops else np.zeros((0, 2))
        self.hops.setData(hp[:, 0], hp[:, 1])
        if flow is not None and flow.centre is not None:
            self.centre.setPos(float(flow.centre[0]), float(flow.centre[1]))
            self.centre.show()
        else:
            self.centre.hide()
        if self.selected >= len(curves):
            self.selected, self.selected_pixel = -1, -1
        self._draw_selection()

    def set_draw_mode(self, on: bool) -> None:
        """While on, a left-button drag over the image draws a stroke (``stroke_drawn``)."""
        self.layer.active = bool(on)
        self.stroke.setData([], [])

    # --- selection ---------------------------------------------------------------------
    def select(self, curve: int, pixel: int = -1) -> None:
        """Select curve ``curve`` (−1: none) and its pixel ``pixel``; emits ``curve_selected``."""
        self.selected, self.selected_pixel = curve, pixel if curve >= 0 else -1
        self._draw_selection()
        self.curve_selected.emit(self.selected, self.selected_pixel)

    def nearest(self, u: float, v: float, tol_px: float) -> tuple[int, int]:
        """(curve, pixel index) of the curve pixel nearest (u, v) within ``tol_px``, else (−1, −1)."""
        best, where = tol_px, (-1, -1)
        for i, c in enumerate(self.flow.curves if self.flow is not None else ()):
            d = np.hypot(c.pixels[:, 0] - u, c.pixels[:, 1] - v)
            k = int(np.argmin(d))
            if d[k] <= best:
                best, where = float(d[k]), (i, k)
        return where

    def pick(self, u: float, v: float, merge: bool = False) -> None:
        """A click at image pixel (u, v): select the nearest curve (none if far), or with
        ``merge`` ask to join the selected curve and that one."""
        i, k = self.nearest(u, v, PICK_SCREEN_PX * self._pixel_size())
        if merge and self.selected >= 0 and i >= 0 and i != self.selected:
            self.merge_requested.emit(self.selected, i)
            return
        self.select(i, k)

    def _pixel_size(self) -> float:
        """Image pixels per screen pixel at the current zoom (1 before the first paint)."""
        w = self.vb.width()
        (x0, x1), _ = self.vb.viewRange()
        return float((x1 - x0) / w) if w > 0 else 1.0

    def _clicked(self, ev) -> None:
        if ev.button() != Qt.MouseButton.LeftButton or self.layer.active:
            return
        p = self.vb.mapSceneToView(ev.scenePos())
        self.pick(p.x(), p.y(), merge=bool(ev.modifiers() & Qt.KeyboardModifier.ShiftModifier))

    def keyPressEvent(self, ev):  # noqa: N802 (Qt override)
        if ev.key() in (Qt.Key.Key_Delete, Qt.Key.Key_Backspace) and self.selected >= 0:
            self.delete_requested.emit(self.selected)
            return
        super().keyPressEvent(ev)

    def _draw_selection(self) -> None:
        c = self.flow.curves[self.selected] if self.flow is not None and self.selected >= 0 else None
        if c is None:
            self.highlight.setData([], [])
            self.pixel_mark.setData([], [])
            return
        self.highlight.setData(c.pixels[:, 0], c.pixels[:, 1])
        k = self.selected_pixel
        self.pixel_mark.setData(*(([c.pixels[k, 0]], [c.pixels[k, 1]]) if 0 <= k < len(c.pixels)
                                  else ([], [])))

    def _centre_dragged(self, item) -> None:
        pos = item.pos()
        self.centre_moved.emit(float(pos.x()), float(pos.y()))
