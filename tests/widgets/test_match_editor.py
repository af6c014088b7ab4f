"""widgets/match_editor.py: add (click left, then right), move (drag), select (click,
Shift+rectangle) and delete (key), through real mouse and key events on the viewport."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QEvent, QPointF, Qt  # noqa: E402
from PySide6.QtGui import QMouseEvent  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

from widgets.match_editor import MatchEditor  # noqa: E402

NONE = Qt.KeyboardModifier.NoModifier


def _send(widget, kind, pos, buttons, mods=NONE):
    button = Qt.MouseButton.LeftButton
    ev = QMouseEvent(kind, QPointF(pos), widget.mapToGlobal(QPointF(pos)),
                     button if kind != QEvent.Type.MouseMove else Qt.MouseButton.NoButton,
                     buttons, mods)
    QApplication.sendEvent(widget, ev)


def _widget_pos(ed, side, uv):
    x, y = ed.to_view(side, [uv])[0]
    return ed.mapFromScene(ed.vb.mapViewToScene(QPointF(x, y)))


def click(ed, side, uv):
    p, left = _widget_pos(ed, side, uv), Qt.MouseButton.LeftButton
    _send(ed.viewport(), QEvent.Type.MouseButtonPress, p, left)
    _send(ed.viewport(), QEvent.Type.MouseButtonRelease, p, Qt.MouseButton.NoButton)


def drag(ed, side, a_uv, b_uv, mods=NONE, steps=6):
    a, b = _widget_pos(ed, side, a_uv), _widget_pos(ed, side, b_uv)
    left = Qt.MouseButton.LeftButton
    _send(ed.viewport(), QEvent.Type.MouseButtonPress, a, left, mods)
    for k in range(1, steps + 1):
        f = k / steps
        _send(ed.viewport(), QEvent.Type.MouseMove, QPointF(a) * (1 - f) + QPointF(b) * f, left, mods)
    _send(ed.viewport(), QEvent.Type.MouseButtonRelease, b, Qt.MouseButton.NoButton, mods)


@pytest.fixture
def ed(qtbot):
    e = MatchEditor()
    qtbot.addWidget(e)
    e.resize(1000, 420)
    e.show()
    qtbot.waitExposed(e)
    # image b has twice image a's resolution: drawn at half scale beside it
    e.set_images(np.full((200, 300), 90, np.uint8), np.full((400, 600), 160, np.uint8))
    e.set_matches([[50, 50], [250, 150]], [[100, 100], [500, 300]], [0, 1])
    QApplication.processEvents()
    return e


def test_coordinates_of_both_images(ed):
    assert ed.scale_b == pytest.approx(0.5)
    side, u, v = ed.to_image(*ed.to_view(1, [[123.0, 45.0]])[0])
    assert (side, u, v) == (1, pytest.approx(123.0), pytest.approx(45.0))
    assert ed.to_image(*ed.to_view(0, [[10.0, 20.0]])[0])[0] == 0
    assert ed.to_image(-50.0, 10.0) is None


def test_add_is_a_click_in_the_left_image_then_in_the_right(ed, qtbot):
    ed.set_add_mode(True)
    got = []
    ed.match_added.connect(lambda *a: got.append(a))
    click(ed, 1, (300, 300))                 # right first: nothing
    assert not got and ed.pending is None
    click(ed, 0, (120, 80))
    assert ed.pending == (pytest.approx(120, abs=1.5), pytest.approx(80, abs=1.5))
    click(ed, 1, (240, 160))
    assert len(got) == 1 and ed.pending is None
    ua, va, ub, vb = got[0]
    assert (ua, va) == (pytest.approx(120, abs=1.5), pytest.approx(80, abs=1.5))
    assert (ub, vb) == (pytest.approx(240, abs=3), pytest.approx(160, abs=3))


def test_drag_moves_a_point_in_its_own_image_pixels(ed):
    got = []
    ed.match_moved.connect(lambda *a: got.append(a))
    drag(ed, 1, (500, 300), (520, 330))
    assert len(got) == 1
    i, side, u, v = got[0]
    assert (i, side) == (1, 1)
    assert (u, v) == (pytest.approx(520, abs=3), pytest.approx(330, abs=3))


def test_click_selects_and_delete_key_requests_the_deletion(ed, qtbot):
    sel, deleted = [], []
    ed.selection_changed.connect(sel.append)
    ed.delete_requested.connect(deleted.append)
    click(ed, 0, (50, 50))
    assert ed.selected == [0] and sel[-1] == [0]
    ed.setFocus()
    qtbot.keyClick(ed, Qt.Key.Key_Delete)
    assert deleted == [[0]]
    click(ed, 0, (150, 20))                 # the background clears the selection
    assert ed.selected == []


def test_shift_rectangle_selects_the_matches_inside(ed):
    drag(ed, 0, (200, 100), (290, 190), mods=Qt.KeyboardModifier.ShiftModifier)
    assert ed.selected == [1]


def test_set_matches_keeps_the_selection_in_range(ed):
    ed.set_selection([0, 1])
    ed.set_matches([[50, 50]], [[100, 100]])
    assert ed.selected == [0] and len(ed.labels) == 2
