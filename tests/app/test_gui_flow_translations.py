"""Step "Self-calibration" with 4 translation sequences: after the flow curves, a line
predicted from the FOEs says whether the directions suit the 4-translation construction;
the solve takes the traced path (docs/algorithms.md §8) to rays up to an affine
transform, and the report says so; a reopened session keeps the curves, not the flows, so
Compute is offered again for the translations."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")


def test_four_translations_are_advised_and_solved_on_the_traced_path(win, qtbot, tmp_path):
    from app.main_window import MainWindow
    from app.steps.flowcal.demo import render_translations
    from core.sim.flow_truth import ray_errors

    cam, seqs = render_translations(tmp_path)
    page = win.page["flowcal"]
    win.go_to("flowcal")
    p = page.presenter
    for name, kind, _paths in seqs:
        assert p.add_sequence([str(tmp_path / name)], kind) == name
    assert p.advice() is None                          # no flows yet: nothing to predict from
    page.run_control.run_btn.click()
    qtbot.waitUntil(lambda: p.job is None, timeout=300_000)
    assert set(p.flows) == {"tr1", "tr2", "tr3", "tr4"}
    adv = p.advice()
    assert adv.suits and len(adv.cycles) == 4
    assert "suit the 4-translation construction" in page.summary.text()
    page.solve_button.click()
    qtbot.waitUntil(lambda: p.job is None, timeout=300_000)
    assert not p.refused and p.ambiguity == "affine" and p.result.path == "traced"
    assert "path: traced" in p.report and "Translations only" in page.summary.text()
    err = np.degrees(ray_errors(cam, p.result.pixels, p.result.directions, "affine"))
    assert np.median(err[np.isfinite(err)]) < 4.0
    assert not p.to_compute() and not page.run_control.run_btn.isEnabled()
    assert win.save_to(str(tmp_path / "s.raycal"))
    other = MainWindow(interactive=False, autosave_ms=3_600_000)
    qtbot.addWidget(other)
    assert other.open_session(str(tmp_path / "s.raycal"), ask=False)
    other.go_to("flowcal")
    again = other.page["flowcal"]
    assert [s.name for s in again.presenter.to_compute()] == ["tr1", "tr2", "tr3", "tr4"]
    assert again.run_control.run_btn.isEnabled()
