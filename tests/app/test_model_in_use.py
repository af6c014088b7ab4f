"""The model in use is explicit: after a comparison it is the recommended model unless the
user chose another; never "whichever was computed last". The sidebar, the perspective
views and the export all use that one."""
from __future__ import annotations

import dataclasses

import pytest

pytest.importorskip("pytestqt")

from app.steps.comparison import ComparisonPresenter  # noqa: E402
from app.steps.export.presenter import ExportPresenter  # noqa: E402
from app.steps.perspective.presenter import PerspectivePresenter  # noqa: E402
from core.calib.compare import compare_models  # noqa: E402


@pytest.fixture(scope="module")
def fitted(sim_matches):
    """Three parametric fits of the simulated set, in the order pinhole, fisheye, unified
    (unified computed last), without a recommendation of their own."""
    ms, _cam = sim_matches
    return compare_models(ms, ("pinhole", "fisheye", "unified"), image_size=ms.image_size,
                          cv=False)


def recommending(cmp, name):
    return dataclasses.replace(cmp, recommended=name, reason=f"{name} for the test")


def test_after_compare_the_recommended_model_is_in_use(qtbot, ctx, sim_matches, fitted):
    ms, _cam = sim_matches
    st = ctx.state
    st.set_matches(ms)
    p = ComparisonPresenter(ctx)
    with qtbot.waitSignal(st.chosen_changed, timeout=5_000) as sig:
        p.control.finished.emit(recommending(fitted, "fisheye"))   # a comparison run ends
    assert sig.args == ["fisheye"]
    assert list(st.calibrations)[-1] == "unified"                   # not the last computed
    assert st.chosen == "fisheye" and st.chosen_calibration()[0] == "fisheye"
    assert PerspectivePresenter(ctx).model()[0] == "fisheye"
    assert ExportPresenter(ctx, lambda _p: None).chosen()[0] == "fisheye"
    assert p.badge() == "using fisheye"
    assert any("In use: <b>fisheye</b> (the recommended model)" in s for s in p.summary_lines())
    # a calibration computed later (the chaining step) does not take over
    st.set_calibration("generic-central", fitted.calibrations["pinhole"])
    assert st.chosen_calibration()[0] == "fisheye"


def test_the_users_choice_survives_a_new_comparison(qtbot, ctx, sim_matches, fitted):
    ms, _cam = sim_matches
    st = ctx.state
    st.set_matches(ms)
    p = ComparisonPresenter(ctx)
    p.control.finished.emit(recommending(fitted, "fisheye"))
    p.choose("pinhole")
    p.control.finished.emit(recommending(fitted, "unified"))
    assert st.chosen == "pinhole" and ExportPresenter(ctx, lambda _p: None).chosen()[0] == "pinhole"
    assert any("(your choice)" in s for s in p.summary_lines())
    st.set_matches(ms.copy())                         # new detections: no choice any more
    assert st.chosen_calibration() == (None, None)
    p.control.finished.emit(recommending(fitted, "unified"))
    assert st.chosen == "unified"


def test_without_a_recommendation_no_model_is_silently_in_use(qtbot, ctx, sim_matches, fitted):
    ms, _cam = sim_matches
    ctx.state.set_matches(ms)
    ComparisonPresenter(ctx).control.finished.emit(fitted)    # cross-validation not run
    assert fitted.recommended is None
    assert ctx.state.chosen_calibration() == (None, None)
    assert PerspectivePresenter(ctx).model() == (None, None)


def test_the_sidebar_shows_the_recommended_model_after_compare(win, sim_matches, fitted):
    ms, _cam = sim_matches
    win.state.set_matches(ms)
    win.page["comparison"].presenter.control.finished.emit(recommending(fitted, "fisheye"))
    texts = [win.sidebar.item(k).text() for k in range(win.sidebar.count())]
    assert any("using fisheye" in t for t in texts), texts
    assert not any("unified" in t for t in texts), texts
