"""Review page: Redo by Ctrl+Shift+Z, and the zoom kept across edits, undo and image changes."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import Qt  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402


@pytest.fixture
def review(qtbot, win, sim_matches, tmp_path):
    """The review page on the simulated 6-view set, each view with a grey 640x480 image
    (the last one 320x240)."""
    ms, _ = sim_matches
    ms = ms.copy()
    for k, im in enumerate(ms.images.values()):
        p = tmp_path / f"v{k}.png"
        shape = (240, 320, 3) if k == len(ms) - 1 else (480, 640, 3)  # the last: another size
        cv2.imwrite(str(p), np.full(shape, 60 + 20 * k, np.uint8))
        im.path = str(p)
    win.state.set_matches(ms)
    win.go_to("review")
    page = win.page["review"]
    page.show_image(ms.ids()[0])
    win.activateWindow()  # window shortcuts need the active window (no window manager here)
    qtbot.waitUntil(win.isActiveWindow, timeout=5000)
    return win, page


def test_ctrl_shift_z_redoes(qtbot, review):
    win, page = review
    iid = page.presenter.current
    before = win.state.matches[iid].pixels[3].copy()
    assert page.move_point(3, before[0] + 2.0, before[1] - 1.0)
    moved = win.state.matches[iid].pixels[3].copy()
    QTest.keyClick(win, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
    np.testing.assert_allclose(win.state.matches[iid].pixels[3], before, atol=1e-9)
    QTest.keyClick(win, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier | Qt.KeyboardModifier.ShiftModifier)
    np.testing.assert_allclose(win.state.matches[iid].pixels[3], moved, atol=1e-9)


def test_no_key_sequence_is_bound_twice(win):
    """Two bindings of one sequence make Qt call it ambiguous and fire neither (the X11
    key scheme's Redo is Ctrl+Shift+Z already: this failed under xcb before the fix)."""
    from PySide6.QtGui import QAction
    seen: dict[str, str] = {}
    for a in win.findChildren(QAction):
        for k in a.shortcuts():
            s = k.toString()
            assert s not in seen, f"{s} bound to {seen[s]!r} and {a.text()!r}"
            seen[s] = a.text()
    assert "Ctrl+Shift+Z" in seen
def _zoom(page):
    page.view.vb.setRange(xRange=(100, 160), yRange=(200, 245), padding=0)
    return np.array(page.view.vb.viewRange())


def test_zoom_kept_after_drag_undo_and_image_change(qtbot, review):
    win, page = review
    iid = page.presenter.current
    zoom = _zoom(page)
    p = win.state.matches[iid].pixels[5]
    assert page.move_point(5, p[0] + 1.0, p[1] + 0.5)
    np.testing.assert_allclose(page.view.vb.viewRange(), zoom, atol=0.5)
    win.state.undo_stack.undo()
    np.testing.assert_allclose(page.view.vb.viewRange(), zoom, atol=0.5)
    win.state.undo_stack.redo()
    np.testing.assert_allclose(page.view.vb.viewRange(), zoom, atol=0.5)
    page.thumbs.step(1)
    assert page.presenter.current != iid
    np.testing.assert_allclose(page.view.vb.viewRange(), zoom, atol=0.5)
    page.show_image(win.state.matches.ids()[-1])  # another size: the whole image
    (x0, x1), (y0, y1) = page.view.vb.viewRange()
    assert x0 <= 0 and x1 >= 319 and y0 <= 0 and y1 >= 239 and x1 - x0 < 400
