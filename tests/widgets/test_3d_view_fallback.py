"""The 3D pose/ray view never crashes without OpenGL: it falls back to an off-screen
render shown as an image, with a note saying so."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from widgets.view3d import RayPoseView, Scene, gl_available  # noqa: E402


def scene():
    g = np.array([[x, y, 0.0] for y in range(4) for x in range(5)], float)
    grids = [g + [0, 0, 10], g @ np.diag([1, 1, 1]) + [2, 1, 12]]
    ends = np.vstack(grids)
    starts = np.zeros_like(ends)
    return Scene(grids=grids, labels=["a", "b"], ray_starts=starts, ray_ends=ends,
                 ray_values=np.linspace(0, 1, len(ends)), center=np.zeros(3), highlight={1})


@pytest.mark.parametrize("why", ["env", "platform"])
def test_no_opengl_gives_a_still_render_with_a_note(qtbot, monkeypatch, why):
    if why == "env":
        monkeypatch.setenv("RAYCAL_NO_GL", "1")
    else:
        monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    ok, reason = gl_available()
    assert not ok and reason
    v = RayPoseView()
    qtbot.addWidget(v)
    assert v.mode == "still" and "still render" in v.note.text()
    v.set_scene(scene())
    img = v.last_image
    assert img is not None and img.ndim == 3 and img.shape[2] == 3
    bg = np.array([0.11, 0.12, 0.14]) * 255
    drawn = np.abs(img.astype(float) - bg).sum(axis=2) > 40
    assert drawn.mean() > 0.01  # grids and rays were drawn, not just the background
    assert not v.still.pixmap().isNull()


def test_empty_scene_renders(qtbot, monkeypatch):
    monkeypatch.setenv("RAYCAL_NO_GL", "1")
    v = RayPoseView()
    qtbot.addWidget(v)
    v.set_scene(Scene())
    assert v.last_image is not None


def test_an_axial_scene_draws_its_axis(qtbot, monkeypatch):
    monkeypatch.setenv("RAYCAL_NO_GL", "1")
    v = RayPoseView()
    qtbot.addWidget(v)
    s = scene()
    s.center = None
    v.set_scene(s)
    without = v.last_image.astype(int)
    s.axis = (np.array([2.0, 1.5, 5.0]), np.array([0.0, 0.0, 1.0]))
    v.set_scene(s)
    red = (v.last_image[..., 0] > 180) & (v.last_image[..., 1] < 110) & (v.last_image[..., 2] < 110)
    red_before = (without[..., 0] > 180) & (without[..., 1] < 110) & (without[..., 2] < 110)
    assert red.sum() > red_before.sum() + 20  # the red axis line
