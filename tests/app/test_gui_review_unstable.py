"""Review shows the corners whose refinement was unstable: drawn apart on the image,
counted in the image's description and in the step's summary, and no longer marked
once the user moves one (it then counts in calibration again)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.images import ImageCache  # noqa: E402
from app.steps.review.view import ReviewPage  # noqa: E402
from core.matches import FLAG_UNSTABLE, observation_weights  # noqa: E402
from widgets.colors import UNSTABLE_RGB  # noqa: E402


@pytest.fixture
def page(qtbot, ctx, sim_matches):
    ms = sim_matches[0].copy()
    ids = ms.ids()
    ms[ids[0]].point_flags[[2, 5]] |= FLAG_UNSTABLE
    ms[ids[1]].point_flags[7] |= FLAG_UNSTABLE
    ms[ids[0]].sigma_px[:] = 0.05
    ctx.state.set_matches(ms)
    p = ReviewPage(ctx, ImageCache())
    qtbot.addWidget(p)
    p.show_image(ids[0])
    return p


def _ring_colours(view):
    """Pen colour (r, g, b) of each drawn point."""
    return [tuple(pt.pen().color().getRgb()[:3]) for pt in view.points.points()]


def test_unstable_corners_drawn_apart_and_counted(page, ctx):
    im = page.presenter.image()
    marked = page.view.points.marked
    assert marked.shape == (len(im),) and np.flatnonzero(marked).tolist() == [2, 5]
    rings = _ring_colours(page.view)
    assert [i for i, c in enumerate(rings) if c == UNSTABLE_RGB] == [2, 5]
    symbols = [pt.symbol() for pt in page.view.points.points()]
    assert symbols[2] == symbols[5] != symbols[0]
    assert "3 unstable corners" in page.badge()
    text = "<br>".join(page.presenter.describe(2))
    assert "unstable corners: 2" in text and "corner σ 0.050 px" in text
    assert "left out of calibration" in text
    assert observation_weights(im)[[2, 5]].tolist() == [0.0, 0.0]


def test_moving_an_unstable_corner_makes_it_count_again(page, ctx):
    im = page.presenter.image()
    u, v = im.pixels[5]
    assert page.move_point(5, u + 0.5, v)
    assert np.flatnonzero(page.view.points.marked).tolist() == [2]
    assert observation_weights(page.presenter.image())[5] == 1.0
    assert "2 unstable corners" in page.badge()
    ctx.state.undo_stack.undo()
    assert np.flatnonzero(page.view.points.marked).tolist() == [2, 5]
