"""Shared GUI fixtures: a main window with its own settings home, shown at a fixed size."""
from __future__ import annotations

import pytest


@pytest.fixture
def win(qtbot, tmp_path, monkeypatch):
    """A MainWindow (no dialogs, no autosave during the test) shown at 1500×940 px; a test
    module may override it by a ``win`` fixture of its own."""
    from app.main_window import MainWindow

    monkeypatch.setenv("RAYCAL_HOME", str(tmp_path / "home"))
    w = MainWindow(interactive=False, autosave_ms=3_600_000)
    qtbot.addWidget(w)
    w.resize(1500, 940)
    w.show()
    qtbot.waitExposed(w)
    return w


@pytest.fixture
def ctx(qtbot):
    """A step Context without a window: a fresh SessionState, a JobRunner, and the
    messages recorded in ``ctx.messages`` as (level, text); go_to records the step."""
    from app.jobs import JobRunner
    from app.state import SessionState
    from app.steps.base import Context

    messages: list[tuple[str, str]] = []
    c = Context(SessionState(), JobRunner(), lambda t: messages.append(("info", t)),
                lambda t: messages.append(("error", t)), lambda k: messages.append(("go_to", k)))
    c.messages = messages
    yield c
    c.runner.cancel_all()
    c.runner.wait(30_000)


@pytest.fixture(scope="session")
def sim_matches():
    """A MatchSet of 6 chessboard views (8x6 corners, 25 mm) seen by a simulated pinhole
    camera (640x480 px) with 0.1 px noise, and that camera."""
    from core.sim import make_camera, observe_sparse, planar_grid, random_poses

    cam = make_camera("pinhole", image_size=(640, 480), seed=0)
    ids, pts = planar_grid(8, 6, 25.0)
    R, t = random_poses(cam, pts, 6, seed=1)
    scene = observe_sparse(cam, ids, pts, R, t, noise_px=0.1, seed=2, target="chessboard:8x6:25mm")
    return scene.matches, cam
