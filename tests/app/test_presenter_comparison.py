"""The model-comparison presenter without a window: its model list, the choice of
models, a comparison run in the background and the rows it leaves in the session."""
from __future__ import annotations

import pytest

pytest.importorskip("pytestqt")

from app.steps.comparison import ComparisonPresenter  # noqa: E402
from app.steps.comparison.presenter import DEFAULT_MODELS  # noqa: E402
from core.calib.compare import MODELS  # noqa: E402


def test_the_model_list_is_the_cores_with_the_defaults_ticked(ctx):
    p = ComparisonPresenter(ctx)
    assert p.model_names == tuple(MODELS)
    assert p.models == tuple(m for m in MODELS if m in DEFAULT_MODELS) and p.cv
    p.set_models(("generic-central", "no-such-model", "pinhole"), cv=False)
    assert p.models == ("pinhole", "generic-central") and not p.cv  # the core's order
    p.set_models(())
    assert p.run() is None and ctx.messages[-1] == ("error", "tick at least one model to compare")
    assert not ctx.runner.busy()


def test_a_comparison_run_fills_the_session_and_the_table(qtbot, ctx, sim_matches):
    ms, _cam = sim_matches
    ctx.state.set_matches(ms)
    p = ComparisonPresenter(ctx)
    p.set_models(("pinhole",), cv=False)
    with qtbot.waitSignal(p.control.finished, timeout=120_000):
        assert p.run() is not None
    cmp = ctx.state.comparison
    assert [r["model"] for r in cmp.rows] == ["pinhole"]
    assert ctx.state.calibrations["pinhole"].rms_px() < 0.2  # 0.1 px noise per coordinate
    assert [r["model"] for r in p.rows()] == ["pinhole"]
    assert p.summary_lines()[0].startswith("Recommended:")
    errors, pixels, vectors, path, iid = p.residual_field("pinhole")
    assert len(errors) == ms.n_observations() and path is None  # every observation's length
    assert p.residual_images("pinhole") == ms.ids() and iid == ms.ids()[0]
    assert len(pixels) == len(vectors) == len(ms[iid])  # the vectors of one image
    last = ms.ids()[-1]
    _e, pixels, _v, _p, iid = p.residual_field("pinhole", last)
    assert iid == last and len(pixels) == len(ms[last])
    assert p.residual_field("fisheye") is None
    p.choose("pinhole")
    assert ctx.state.chosen == "pinhole" and p.badge() == "using pinhole"


def test_degenerate_configuration_warnings_are_shown(qtbot, ctx):
    """All boards parallel: the pinhole fit's degeneracy warning, naming the undetermined
    intrinsics, is among the sentences under the table (issue #19)."""
    from core.sim import make_camera, observe_sparse, planar_grid, random_poses

    cam = make_camera("pinhole", image_size=(640, 480), seed=1)
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(cam, pts, 6, seed=2, mode="parallel")
    ms = observe_sparse(cam, ids, pts, R, t, noise_px=0.3, seed=3, target="chessboard:9x6:1").matches
    ctx.state.set_matches(ms)
    p = ComparisonPresenter(ctx)
    p.set_models(("pinhole",), cv=False)
    with qtbot.waitSignal(p.control.finished, timeout=120_000):
        assert p.run() is not None
    lines = [x for x in p.summary_lines() if "degenerate configuration" in x]
    assert len(lines) == 1 and "pinhole" in lines[0] and "parallel" in lines[0]
    assert "fx ±" in lines[0]


def test_a_cross_validated_run_uses_the_worker_processes_and_cancels_at_once(qtbot, ctx,
                                                                           sim_matches):
    """The GUI's Compare runs the core's parallel path (worker processes, started from
    the job's thread); Cancel ends the run with its workers, the session untouched."""
    import multiprocessing as mp

    from core.pool import drop_pool

    ms, _cam = sim_matches
    ctx.state.set_matches(ms)
    drop_pool()
    before = set(mp.active_children())         # another pool's workers (detection) stay

    def workers():
        return set(mp.active_children()) - before

    p = ComparisonPresenter(ctx)
    p.set_models(("generic-central", "generic-noncentral"), cv=True)
    with qtbot.waitSignal(p.control.cancelled, timeout=120_000):
        assert p.run() is not None
        qtbot.waitUntil(lambda: len(workers()) == 2, timeout=60_000)
        p.control.cancel()
    assert not workers()
    assert ctx.state.comparison is None and not ctx.state.calibrations
    assert not p.control.busy()
