"""Pose-chaining page: the "Flip side" button and the mirror toggle (docs/algorithms.md §13 row 7).

After a generic central calibration of planar grids, the button is enabled; pressing it
with a grid selected re-runs the calibration in the background with that grid flipped
(its points reflected through the centre), and pressing it again restores the automatic
side. The mirror toggle re-runs with every pose reflected through the reference plane.
"""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import Qt  # noqa: E402

from app.main_window import MainWindow  # noqa: E402
from core.sim.scenes import dense_scene  # noqa: E402


@pytest.fixture
def page(qtbot, tmp_path, monkeypatch):
    monkeypatch.setenv("RAYCAL_HOME", str(tmp_path / "home"))
    win = MainWindow(interactive=False, autosave_ms=3_600_000)
    qtbot.addWidget(win)
    win.show()
    ms, _ = dense_scene("pinhole", K=6, seed=0)
    win.state.set_matches(ms)
    win.go_to("chaining")
    chain = win.page["chaining"]
    yield win, chain
    win.runner.cancel_all()
    win.runner.wait(30_000)


def run_and_wait(qtbot, win, chain, action):
    before = win.state.calibrations.get("generic-central")
    action()
    qtbot.waitUntil(lambda: chain.presenter.job is None and not win.runner.busy()
                    and win.state.calibrations.get("generic-central") is not before,
                    timeout=60_000)
    return win.state.calibrations["generic-central"]


def select(chain, iid):
    for r in range(chain.grids.rowCount()):
        if chain.grids.item(r, 0).data(Qt.ItemDataRole.UserRole) == iid:
            chain.grids.selectRow(r)
            return
    raise AssertionError(f"grid {iid} not in the table")


def mapped(cal, ms, iid):
    j = cal.image_ids.index(iid)
    return ms[iid].points @ cal.R[j].T + cal.t[j]


@pytest.mark.slow
def test_flip_button_reruns_with_the_grid_flipped(qtbot, page):
    win, chain = page
    ms = win.state.matches
    assert chain.presenter.model_name == "generic-central"
    assert not chain.flip_btn.isEnabled()              # nothing to flip before a calibration
    auto = run_and_wait(qtbot, win, chain, chain.run)
    assert chain.flip_btn.isEnabled() and chain.mirror_box.isEnabled()
    g = auto.image_ids[2]
    select(chain, g)
    assert chain.selected_grid() == g
    cal = run_and_wait(qtbot, win, chain, chain.flip_btn.click)
    assert cal.info["flipped"] == [g] and chain.presenter.flips == {g}
    assert win.state.settings["chain"]["flips"] == [g]
    O = auto.model.center
    assert np.allclose(mapped(cal, ms, g), 2 * O - mapped(auto, ms, g), atol=1e-8)
    assert any("forced" in w for w in cal.warnings)
    row = next(r for r in range(chain.grids.rowCount())
               if chain.grids.item(r, 0).data(Qt.ItemDataRole.UserRole) == g)
    assert chain.grids.item(row, 2).text() == "flipped"
    # pressed again: back to the automatic side, the exact solution
    select(chain, g)
    back = run_and_wait(qtbot, win, chain, chain.flip_btn.click)
    assert back.info["flipped"] == [] and chain.presenter.flips == set()
    assert np.allclose(mapped(back, ms, g), mapped(auto, ms, g), atol=1e-9)
    # the mirror toggle: every pose reflected through the reference grid's plane
    mir = run_and_wait(qtbot, win, chain, lambda: chain.mirror_box.setChecked(True))
    M = np.diag([1.0, 1.0, -1.0])
    assert mir.info["mirror"] is True and win.state.settings["chain"]["mirror"] is True
    assert np.allclose(mir.t, auto.t @ M, atol=1e-8)
