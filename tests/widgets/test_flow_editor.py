"""The flow-curve editor widget: it draws a MotionFlow (closed / open / edited curves, hop
pixels, fits, the centre), selects by click, and turns gestures into signals — a
stroke in draw mode, shift-click merge, the Delete key, the centre's drag — without
ever changing the flow itself."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QEvent, QPointF, Qt  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402
from test_point_editing_view import _send  # noqa: E402

from core.selfcal import flow_edits as fe  # noqa: E402
from core.selfcal.flow_curves import FlowCurve, MotionFlow  # noqa: E402
from core.selfcal.flow_fit import fit_points  # noqa: E402
from widgets.flow_editor import FlowEditor  # noqa: E402


def circle(r, n=24, c=(80.0, 50.0)):
    t = 2 * np.pi * np.arange(n) / n
    return np.column_stack([c[0] + r * np.cos(t), c[1] + r * np.sin(t)])


@pytest.fixture
def editor(qtbot):
    ed = FlowEditor()
    qtbot.addWidget(ed)
    ed.resize(640, 400)
    ed.show()
    qtbot.waitExposed(ed)
    ed.set_image(np.full((100, 160), 90, np.uint8))
    flow = MotionFlow("rot1", "rotation", (
        FlowCurve(circle(40.0), "rot1", closed=True, hop_count=24.0),
        FlowCurve(circle(20.0)[:10], "rot1"),
        FlowCurve(circle(30.0)[:6], "rot1", hops=False, edited=True)), centre=np.array([80.0, 50.0]))
    ed.set_flow(fe.refit(flow, 0, "ellipse"))
    QApplication.processEvents()
    return ed


def test_curves_are_drawn_by_kind(editor):
    x, _ = editor.closed_curves.getData()
    assert len(x) == 0                         # curve 0 was re-fitted: edited
    assert len(editor.edited.getData()[0]) == 25 + 6 and len(editor.chains.getData()[0]) == 10
    assert len(editor.hops.data) == 24 + 10    # hop pixels of the hop chains only
    u, v, a, b, _phi = editor.flow.curves[0].fit.params
    poly = fit_points(editor.flow.curves[0].fit)
    np.testing.assert_allclose(np.hypot(poly[:, 0] - 80, poly[:, 1] - 50), 40.0, atol=0.05)
    assert editor.centre.isVisible()
    editor.set_flow(None)
    assert not editor.centre.isVisible() and len(editor.chains.getData()[0]) == 0


def test_click_selects_and_shift_click_asks_to_merge(editor, qtbot):
    got = []
    editor.curve_selected.connect(lambda c, k: got.append(("sel", c, k)))
    editor.merge_requested.connect(lambda a, b: got.append(("merge", a, b)))
    flow = editor.flow
    editor.pick(*flow.curves[1].pixels[4])
    editor.pick(*flow.curves[2].pixels[1], merge=True)
    editor.pick(150.0, 5.0)                    # far from every curve: nothing selected
    assert got == [("sel", 1, 4), ("merge", 1, 2), ("sel", -1, -1)]
    assert editor.flow is flow                 # the widget never edits


def test_the_delete_key_asks_to_delete_the_selection(editor, qtbot):
    got = []
    editor.delete_requested.connect(got.append)
    editor.select(2)
    editor.setFocus()
    qtbot.keyClick(editor, Qt.Key.Key_Delete)
    assert got == [2]


def slow_drag(qtbot, view, a_uv, b_uv, steps=8):
    """A left-button drag with pauses (pyqtgraph drops mouse moves closer than ~17 ms)."""
    vp, left = view.viewport(), Qt.MouseButton.LeftButton

    def at(f):
        uv = QPointF(*a_uv) * (1 - f) + QPointF(*b_uv) * f
        return view.mapFromScene(view.vb.mapViewToScene(uv))
    _send(vp, QEvent.Type.MouseButtonPress, at(0.0), left)
    for k in range(1, steps + 1):
        qtbot.wait(25)
        _send(vp, QEvent.Type.MouseMove, QPointF(at(k / steps)), left)
    _send(vp, QEvent.Type.MouseButtonRelease, at(1.0), Qt.MouseButton.NoButton)


def test_a_drag_in_draw_mode_is_a_stroke_in_image_pixels(editor, qtbot):
    strokes = []
    editor.stroke_drawn.connect(strokes.append)
    editor.set_draw_mode(True)
    slow_drag(qtbot, editor, (30.0, 20.0), (120.0, 80.0))
    assert len(strokes) == 1
    s = strokes[0]
    assert s.shape[1] == 2 and len(s) >= 5
    np.testing.assert_allclose(s[0], [30.0, 20.0], atol=1.0)
    np.testing.assert_allclose(s[-1], [120.0, 80.0], atol=1.0)
    r = s - [30.0, 20.0]
    d = (r[:, 0] * 60.0 - r[:, 1] * 90.0) / np.hypot(90, 60)
    assert np.abs(d).max() < 1.5               # along the dragged line
    editor.set_draw_mode(False)
    (x0, x1), _ = editor.vb.viewRange()
    slow_drag(qtbot, editor, (30.0, 20.0), (120.0, 80.0))  # not drawing: the drag pans the view
    assert len(strokes) == 1 and editor.vb.viewRange()[0] != [x0, x1]


def test_dragging_the_centre_is_a_signal(editor, qtbot):
    got = []
    editor.centre_moved.connect(lambda u, v: got.append((u, v)))
    slow_drag(qtbot, editor, (80.0, 50.0), (90.0, 45.0))
    assert len(got) == 1 and np.hypot(got[0][0] - 90, got[0][1] - 45) < 1.0
    np.testing.assert_allclose(editor.flow.centre, [80.0, 50.0])
    assert QPointF(editor.centre.pos()) != QPointF(80.0, 50.0)
