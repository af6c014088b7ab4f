"""A match editor: two images side by side in one zoomable view, matches drawn as numbered
points joined by lines; add, move, delete and select matches.

    editor = MatchEditor()
    editor.set_images(img_a, img_b)                  # (H, W[, 3]) uint8 each, any sizes
    editor.set_matches(px_a, px_b, status)           # (N, 2), (N, 2) px, (N,) 0 auto 1 outlier 2 manual
    editor.match_added.connect(lambda ua, va, ub, vb: ...)
    editor.match_moved.connect(lambda i, side, u, v: ...)
    editor.delete_requested.connect(lambda indices: ...)
    editor.selection_changed.connect(lambda indices: ...)

The editor never changes its matches itself: it emits what the user did, and the owner
applies the edit (through its undo stack) and calls :meth:`set_matches` again. Image a is
on the left, image b on the right, scaled to image a's height (pixels keep the convention
of the images: origin at the centre of the top-left pixel, v down).

Mouse and keys: click a point to select its match (Ctrl+click adds to the selection);
Shift+drag draws a rectangle that selects the matches with a point inside; drag a point
to move it; in add mode (:meth:`set_add_mode`) click in the left image, then in the right
one, to add a match (Escape drops the first click); Delete deletes the selected matches.
Wheel zooms, dragging the background pans.
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtWidgets import QGraphicsRectItem

STATUS_RGB = {0: (64, 200, 96), 1: (230, 60, 60), 2: (255, 176, 32)}   # auto, outlier, manual
SELECTED_RGB = (80, 170, 255)
PENDING_RGB = (255, 255, 255)
GAP = 0.04        # space between the images, fraction of image a's width
MAX_LABELS = 400  # matches numbered when there are at most this many
LINE_ALPHA = 110  # opacity (0–255) of the lines joining unselected matches


class _Points(pg.ScatterPlotItem):
    """The 2N match endpoints in view coordinates; a point can be dragged."""

    def __init__(self, editor: "MatchEditor"):
        super().__init__(pxMode=True, size=9, hoverable=True)
        self.editor = editor
        self._drag: tuple[int, int] | None = None
        self._offset = QPointF(0, 0)

    def mouseClickEvent(self, ev):  # noqa: N802 (Qt override)
        pts = self.pointsAt(ev.pos())
        if ev.button() != Qt.MouseButton.LeftButton or len(pts) == 0 or self.editor.add_mode:
            ev.ignore()
            return
        index, _side = pts[0].data()
        self.editor.click_match(int(index), ev.modifiers() & Qt.KeyboardModifier.ControlModifier)
        ev.accept()

    def mouseDragEvent(self, ev):  # noqa: N802 (Qt override)
        if ev.button() != Qt.MouseButton.LeftButton or ev.modifiers() & Qt.KeyboardModifier.ShiftModifier:
            ev.ignore()
            return
        if ev.isStart():
            pts = self.pointsAt(ev.buttonDownPos())
            if len(pts) == 0:
                ev.ignore()
                return
            self._drag = tuple(int(x) for x in pts[0].data())
            self._offset = pts[0].pos() - ev.buttonDownPos()
        elif self._drag is None:
            ev.ignore()
            return
        p = ev.pos() + self._offset
        index, side = self._drag
        self.editor.preview_move(index, side, p.x(), p.y())
        if ev.isFinish():
            self._drag = None
            self.editor.finish_move(index, side, p.x(), p.y())
        ev.accept()


class _Box(pg.ViewBox):
    """The view box: Shift+drag draws the selection rectangle, any other drag pans."""

    def __init__(self, editor: "MatchEditor"):
        super().__init__(lockAspect=True, invertY=True, enableMenu=False)
        self.editor = editor
        self.band = QGraphicsRectItem()
        self.band.setPen(pg.mkPen(SELECTED_RGB, width=1, style=Qt.PenStyle.DashLine))
        self.band.setBrush(pg.mkBrush(*SELECTED_RGB, 40))
        self.band.setZValue(1e9)
        self.band.hide()
        self.addItem(self.band, ignoreBounds=True)

    def mouseDragEvent(self, ev, axis=None):  # noqa: N802 (Qt override)
        if not (ev.button() == Qt.MouseButton.LeftButton
                and ev.modifiers() & Qt.KeyboardModifier.ShiftModifier):
            super().mouseDragEvent(ev, axis)
            return
        ev.accept()
        rect = QRectF(self.mapToView(ev.buttonDownPos()), self.mapToView(ev.pos())).normalized()
        self.band.setRect(rect)
        self.band.setVisible(not ev.isFinish())
        if ev.isFinish():
            self.editor.select_rect(rect.left(), rect.top(), rect.right(), rect.bottom())


class MatchEditor(pg.GraphicsLayoutWidget):
    """Side-by-side match editor (see the module docstring). Signals:

    ``match_added(ua, va, ub, vb)``, ``match_moved(index, side, u, v)`` (side 0: image a,
    1: image b), ``delete_requested(list)``, ``selection_changed(list)`` (sorted indices).
    """

    match_added = Signal(float, float, float, float)
    match_moved = Signal(int, int, float, float)
    delete_requested = Signal(object)
    selection_changed = Signal(object)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setBackground((24, 26, 30))
        self.vb = _Box(self)
        self.addItem(self.vb)
        self.items = [pg.ImageItem(axisOrder="row-major"), pg.ImageItem(axisOrder="row-major")]
        for it in self.items:
            self.vb.addItem(it)
        self.lines = {k: pg.PlotCurveItem(pen=pg.mkPen(*rgb, LINE_ALPHA, width=1.2))
                      for k, rgb in STATUS_RGB.items()}
        self.lines["selected"] = pg.PlotCurveItem(pen=pg.mkPen(SELECTED_RGB, width=2.5))
        for it in self.lines.values():
            self.vb.addItem(it)
        self.points = _Points(self)
        self.vb.addItem(self.points)
        self.pending_item = pg.ScatterPlotItem(size=14, symbol="+", pen=pg.mkPen(PENDING_RGB, width=2))
        self.vb.addItem(self.pending_item)
        self.labels: list[pg.TextItem] = []
        self.shapes = [(0, 0), (0, 0)]          # (h, w) of each image
        self.offset, self.scale_b = 0.0, 1.0    # image b at x = offset + scale_b * u
        self.px = [np.zeros((0, 2)), np.zeros((0, 2))]
        self.status = np.zeros(0, np.int8)
        self.selected: list[int] = []
        self.add_mode = False
        self.pending: tuple[float, float] | None = None
        self.scene().sigMouseClicked.connect(self._scene_clicked)

    # --- coordinates --------------------------------------------------------------------
    def to_view(self, side: int, uv: np.ndarray) -> np.ndarray:
        """(N, 2) view coordinates of pixels (N, 2) of image ``side`` (0: a, 1: b)."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        if side == 0:
            return uv.copy()
        return np.column_stack([self.offset + self.scale_b * uv[:, 0], self.scale_b * uv[:, 1]])

    def to_image(self, x: float, y: float) -> tuple[int, float, float] | None:
        """(side, u, v) of the image under view point (x, y), or None off both images."""
        for side in (0, 1):
            h, w = self.shapes[side]
            s, ox = (1.0, 0.0) if side == 0 else (self.scale_b, self.offset)
            u, v = (x - ox) / s, y / s
            if w and -0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5:
                return side, u, v
        return None

    # --- content ------------------------------------------------------------------------
    def set_images(self, img_a: np.ndarray | None, img_b: np.ndarray | None) -> None:
        """Show two images (either may be None); the view is reset to show both."""
        for side, img in enumerate((img_a, img_b)):
            item = self.items[side]
            if img is None:
                item.clear()
                self.shapes[side] = (0, 0)
                continue
            item.setImage(np.asarray(img), autoLevels=False, levels=(0, 255))
            self.shapes[side] = tuple(int(x) for x in np.asarray(img).shape[:2])
        (ha, wa), (hb, wb) = self.shapes
        self.scale_b = ha / hb if ha and hb else 1.0
        self.offset = wa + GAP * max(wa, 1) if wa else 0.0
        for side in (0, 1):
            h, w = self.shapes[side]
            s, ox = (1.0, 0.0) if side == 0 else (self.scale_b, self.offset)
            self.items[side].setRect(ox - 0.5 * s, -0.5 * s, s * w, s * h)
        width = self.offset + self.scale_b * wb if wb else wa
        height = max(ha, self.scale_b * hb)
        if width and height:
            self.vb.setRange(xRange=(-0.5, width - 0.5), yRange=(-0.5, height - 0.5), padding=0.02)
        self._redraw()

    def set_matches(self, px_a, px_b, status=None) -> None:
        """Matches: px_a, px_b (N, 2) px; status (N,) 0 auto, 1 outlier, 2 manual (default 0).
        The selection keeps the indices still in range."""
        self.px = [np.asarray(px_a, float).reshape(-1, 2), np.asarray(px_b, float).reshape(-1, 2)]
        n = len(self.px[0])
        self.status = np.zeros(n, np.int8) if status is None else np.asarray(status, np.int8).reshape(n)
        self.selected = [i for i in self.selected if i < n]
        self._redraw()

    def set_add_mode(self, on: bool) -> None:
        self.add_mode = bool(on)
        self.set_pending(None)

    def set_pending(self, uv) -> None:
        """The first click of a match being added (pixel of image a), or None."""
        self.pending = None if uv is None else (float(uv[0]), float(uv[1]))
        pts = self.to_view(0, [self.pending]) if self.pending else np.zeros((0, 2))
        self.pending_item.setData(pos=pts)

    # --- selection ----------------------------------------------------------------------
    def set_selection(self, indices, emit: bool = True) -> None:
        sel = sorted({int(i) for i in indices if 0 <= int(i) < len(self.status)})
        if sel == self.selected:
            return
        self.selected = sel
        self._redraw()
        if emit:
            self.selection_changed.emit(list(sel))

    def click_match(self, index: int, extend: bool = False) -> None:
        """A click on match ``index``: select it (``extend``: toggle it in the selection)."""
        if extend:
            self.set_selection(set(self.selected) ^ {index})
        else:
            self.set_selection([index])

    def select_rect(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """Select the matches with an endpoint inside the view rectangle [x0, x1] × [y0, y1]."""
        inside = np.zeros(len(self.status), bool)
        for side in (0, 1):
            p = self.to_view(side, self.px[side])
            inside |= (p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1)
        self.set_selection(np.flatnonzero(inside))

    # --- edits (emitted, never applied here) ---------------------------------------------
    def click(self, x: float, y: float) -> None:
        """A left click at view point (x, y) away from the points: in add mode, the first
        (image a) or second (image b) point of a new match; otherwise clear the selection."""
        hit = self.to_image(x, y)
        if not self.add_mode:
            self.set_selection([])
            return
        if hit is None:
            return
        side, u, v = hit
        if side == 0:
            self.set_pending((u, v))
        elif self.pending is not None:
            ua, va = self.pending
            self.set_pending(None)
            self.match_added.emit(ua, va, u, v)

    def preview_move(self, index: int, side: int, x: float, y: float) -> None:
        """Draw match ``index``'s point of image ``side`` at view point (x, y) while dragged."""
        p = self.px[side].copy()
        s, ox = (1.0, 0.0) if side == 0 else (self.scale_b, self.offset)
        p[index] = ((x - ox) / s, y / s)
        self.px[side] = p
        self._redraw(labels=False)

    def finish_move(self, index: int, side: int, x: float, y: float) -> None:
        s, ox = (1.0, 0.0) if side == 0 else (self.scale_b, self.offset)
        self.match_moved.emit(int(index), int(side), (x - ox) / s, y / s)

    def delete_selected(self) -> None:
        if self.selected:
            self.delete_requested.emit(list(self.selected))

    def keyPressEvent(self, ev):  # noqa: N802 (Qt override)
        if ev.key() in (Qt.Key.Key_Delete, Qt.Key.Key_Backspace):
            self.delete_selected()
        elif ev.key() == Qt.Key.Key_Escape:
            self.set_pending(None)
        else:
            super().keyPressEvent(ev)

    def _scene_clicked(self, ev) -> None:
        if ev.button() != Qt.MouseButton.LeftButton or ev.isAccepted():
            return
        p = self.vb.mapSceneToView(ev.scenePos())
        self.click(p.x(), p.y())

    # --- drawing ------------------------------------------------------------------------
    def _redraw(self, labels: bool = True) -> None:
        a, b = self.to_view(0, self.px[0]), self.to_view(1, self.px[1])
        n = len(a)
        sel = np.zeros(n, bool)
        sel[self.selected] = True
        for key, item in self.lines.items():
            mask = sel if key == "selected" else (self.status == key) & ~sel
            seg = np.empty((2 * int(mask.sum()), 2))
            seg[0::2], seg[1::2] = a[mask], b[mask]
            item.setData(seg[:, 0], seg[:, 1], connect="pairs")
        rgb = [SELECTED_RGB if sel[i] else STATUS_RGB.get(int(s), STATUS_RGB[0])
               for i, s in enumerate(self.status)] * 2
        self.points.setData(pos=np.vstack([a, b]), brush=[pg.mkBrush(*c, 230) for c in rgb],
                            pen=pg.mkPen((15, 15, 15), width=1), size=np.where(np.tile(sel, 2), 12, 9),
                            data=[(i, s) for s in (0, 1) for i in range(n)])
        if labels:
            self._label(a, b)

    def _label(self, a: np.ndarray, b: np.ndarray) -> None:
        for it in self.labels:
            self.vb.removeItem(it)
        self.labels = []
        if len(a) > MAX_LABELS:
            return
        for i in range(len(a)):
            for p in (a[i], b[i]):
                t = pg.TextItem(str(i), color=(235, 235, 235), anchor=(-0.15, 1.0))
                t.setPos(float(p[0]), float(p[1]))
                self.vb.addItem(t, ignoreBounds=True)
                self.labels.append(t)
