"""The image view used for detection review: pixel convention, dragging a point,
adding a point with a click, and the loupe following a pixel."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QEvent, QPointF, Qt  # noqa: E402
from PySide6.QtGui import QMouseEvent  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from widgets.image_view import ImageView, Loupe  # noqa: E402


def _send(widget, kind, pos, buttons):
    button = Qt.MouseButton.LeftButton
    ev = QMouseEvent(kind, QPointF(pos), widget.mapToGlobal(QPointF(pos)),
                     button if kind != QEvent.Type.MouseMove else Qt.MouseButton.NoButton,
                     buttons, Qt.KeyboardModifier.NoModifier)
    QApplication.sendEvent(widget, ev)


def drag(view, start_uv, end_uv, steps=6):
    """Drag with the left button from one image pixel to another, through the viewport."""
    vp = view.viewport()

    def widget_pos(uv):
        scene = view.vb.mapViewToScene(QPointF(*uv))
        return view.mapFromScene(scene)

    a, b = widget_pos(start_uv), widget_pos(end_uv)
    left = Qt.MouseButton.LeftButton
    _send(vp, QEvent.Type.MouseButtonPress, a, left)
    for k in range(1, steps + 1):
        f = k / steps
        _send(vp, QEvent.Type.MouseMove, QPointF(a) * (1 - f) + QPointF(b) * f, left)
    _send(vp, QEvent.Type.MouseButtonRelease, b, Qt.MouseButton.NoButton)


@pytest.fixture
def view(qtbot):
    v = ImageView()
    qtbot.addWidget(v)
    v.resize(640, 480)
    v.show()
    qtbot.waitExposed(v)
    img = np.zeros((100, 160), np.uint8)
    img[40:60, 70:90] = 255
    v.set_image(img)
    pts = np.array([[20.0, 30.0], [80.0, 50.0], [140.0, 70.0]])
    v.set_points(pts, np.full((3, 3), 200, np.uint8), editable=True)
    QApplication.processEvents()
    return v


def test_image_is_placed_with_pixel_centres_at_integers(view):
    r = view.image_item.mapRectToView(view.image_item.boundingRect())
    assert (r.left(), r.top(), r.width(), r.height()) == (-0.5, -0.5, 160, 100)


@pytest.mark.parametrize("target", [(95.0, 20.0), (60.5, 80.25)])
def test_dragging_a_point_moves_it_to_the_drop_pixel(view, qtbot, target):
    moved = []
    view.point_moved.connect(lambda i, u, v: moved.append((i, u, v)))
    drag(view, (80.0, 50.0), target)
    assert len(moved) == 1
    i, u, v = moved[0]
    assert i == 1
    # one screen pixel is 160/640 image pixels at this zoom: allow that quantisation
    assert abs(u - target[0]) < 0.6 and abs(v - target[1]) < 0.6
    np.testing.assert_allclose(view.points.xy[1], (u, v))
    np.testing.assert_array_equal(view.points.xy[[0, 2]], [[20.0, 30.0], [140.0, 70.0]])


def test_dragging_the_background_moves_no_point(view):
    moved = []
    view.point_moved.connect(lambda *a: moved.append(a))
    drag(view, (50.0, 85.0), (110.0, 90.0))
    assert moved == []


def test_read_only_points_cannot_be_dragged(view):
    view.set_points(view.points.xy, view.points.rgb, editable=False)
    moved = []
    view.point_moved.connect(lambda *a: moved.append(a))
    drag(view, (80.0, 50.0), (95.0, 20.0))
    assert moved == []


def test_add_mode_click_requests_a_point_at_that_pixel(view):
    asked = []
    view.add_requested.connect(lambda u, v: asked.append((u, v)))
    view.add_mode = True
    vp = view.viewport()
    pos = view.mapFromScene(view.vb.mapViewToScene(QPointF(120.0, 15.0)))
    _send(vp, QEvent.Type.MouseButtonPress, pos, Qt.MouseButton.LeftButton)
    _send(vp, QEvent.Type.MouseButtonRelease, pos, Qt.MouseButton.NoButton)
    assert len(asked) == 1
    assert abs(asked[0][0] - 120.0) < 0.6 and abs(asked[0][1] - 15.0) < 0.6


def test_loupe_centres_on_the_pixel(qtbot):
    loupe = Loupe(radius_px=5)
    qtbot.addWidget(loupe)
    loupe.set_image(np.zeros((50, 50), np.uint8))
    loupe.look_at(12.25, 30.5)
    (x0, x1), (y0, y1) = loupe.canvas.vb.viewRange()
    assert (x0 + x1) / 2 == pytest.approx(12.25, abs=0.3)
    assert (y0 + y1) / 2 == pytest.approx(30.5, abs=0.3)
    assert loupe.vline.value() == 12.25 and loupe.hline.value() == 30.5
