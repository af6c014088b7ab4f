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
    """The review page on the simulated 6-view set, each view with a grey 640x480 image."""
    ms, _ = sim_matches
    ms = ms.copy()
    for k, im in enumerate(ms.images.values()):
        p = tmp_path / f"v{k}.png"
        cv2.imwrite(str(p), np.full((480, 640, 3), 60 + 20 * k, np.uint8))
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
