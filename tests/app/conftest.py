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
