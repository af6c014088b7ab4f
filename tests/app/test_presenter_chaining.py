"""The pose-chaining presenter without a window: it calibrates a simulated per-pixel
match set in the background, announces the result and keeps its settings."""
from __future__ import annotations

import pytest

pytest.importorskip("pytestqt")

from app.steps.chaining import ChainingPresenter  # noqa: E402
from app.steps.chaining.presenter import SIDE_OPTION_MODELS, rms_at  # noqa: E402

from core.sim.scenes import dense_scene  # noqa: E402


@pytest.fixture
def presenter(ctx):
    ms, _truth = dense_scene("pinhole", K=6, seed=0)
    ctx.state.set_matches(ms)
    return ChainingPresenter(ctx)


def test_it_calibrates_in_the_background_and_announces_the_result(qtbot, ctx, presenter):
    p = presenter
    assert p.calibration() is None and p.step_index == -1 and not p.sides_ready()
    with qtbot.waitSignal(p.control.finished, timeout=120_000) as got:
        job = p.run()
        assert job is not None and p.control.busy()
        assert p.run() is None  # one job at a time
    cal = got.args[0]
    assert ctx.state.calibrations["generic-central"] is cal and not p.control.busy()
    assert cal.rms_px() < 1e-6 and len(cal.image_ids) == 6  # exact data: exact fit
    assert ctx.messages[-1][0] == "info" and ctx.messages[-1][1].startswith("generic-central: RMS")
    assert p.sides_ready()  # planar grids: flip / mirror now apply
    # the chain, step by step: clamped indices, grids in, figures of the latest step with some
    last = len(cal.steps) - 1
    assert p.set_step(99) == last and p.current_step() is cal.steps[last]
    assert p.set_step(0) == 0
    grids_in, rms, new, scene = p.step_state()
    assert grids_in == p.table_order(cal.steps[0].grids_in)  # the grid table's order
    assert set(grids_in) == set(cal.steps[0].grids_in) and new == set(cal.steps[0].image_ids)
    assert len(scene["grids"]) == len(grids_in) and scene["ray_starts"].shape[1] == 3
    assert {scene["labels"][k] for k in scene["highlight"]} == new  # the grids of this step
    assert rms == rms_at(cal, 0)
    rows = p.grid_rows()
    assert [r[0] for r in rows] == ctx.state.matches.ids() and all(r[1] for r in rows)
    assert sum(r[4] for r in rows) == 1  # exactly one reference grid


def test_settings_are_saved_and_come_back_with_the_session(ctx, presenter):
    p = presenter
    assert SIDE_OPTION_MODELS == {"generic-central", "generic-axial", "generic-noncentral"}
    p.set_model("generic-axial")
    p.excluded, p.flips = {"g02"}, {"g01"}
    assert p.set_mirror(True) is None  # saved; nothing to re-run before a calibration
    chain = ctx.state.settings["chain"]
    assert chain == {"model": "generic-axial", "excluded": ["g02"], "flips": ["g01"],
                     "mirror": True, "reference": None}
    other = ChainingPresenter(ctx)
    ctx.state.reset.emit()
    assert (other.model_name, other.excluded, other.flips, other.mirror) == \
        ("generic-axial", {"g02"}, {"g01"}, True)
    assert not ctx.runner.busy()  # a reset starts no job
