"""Review shows the residual outliers the calibration in use flagged: red rings on the
image, a thumbnail filter for the images that have some, a key / button stepping through
them; 'colour by residual' has a colour bar with its px scale; the RMS figures say what
they are (this image with / without its flagged points, all images)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.images import ImageCache  # noqa: E402
from app.steps.review.view import ReviewPage  # noqa: E402
from core.calib.result import Calibration  # noqa: E402
from widgets.colors import FLAGGED_RGB, UNSTABLE_RGB, residual_vmax  # noqa: E402

FLAGGED = {0: [3, 9, 30], 2: [11]}   # image index -> flagged point indices


def _calibration(ms) -> Calibration:
    """A calibration of ``ms`` whose residuals are 0.2 px except 3 px at its outliers."""
    ids = ms.ids()
    res, ray, out = {}, {}, {}
    for k, iid in enumerate(ids):
        n = len(ms[iid])
        r = np.zeros((n, 2))
        r[:, 0] = 0.2
        o = np.zeros(n, bool)
        o[FLAGGED.get(k, [])] = True
        r[o, 0] = 3.0
        res[iid], ray[iid], out[iid] = r, np.zeros(n), o
    used = {i: ~o for i, o in out.items()}
    K = len(ids)
    return Calibration(model=None, frame="camera", image_ids=tuple(ids), R=np.tile(np.eye(3), (K, 1, 1)),
                       t=np.zeros((K, 3)), residuals_px=res, ray_point=ray, outliers=out, used=used)


@pytest.fixture
def page(qtbot, ctx, sim_matches):
    ms = sim_matches[0].copy()
    ctx.state.set_matches(ms)
    p = ReviewPage(ctx, ImageCache())
    qtbot.addWidget(p)
    p.resize(1400, 800)
    ctx.state.set_calibration("pinhole", _calibration(ms))
    p.show_image(ms.ids()[0])
    return p


def _rings(view):
    return [tuple(pt.pen().color().getRgb()[:3]) for pt in view.points.points()]


def test_flagged_points_drawn_with_a_red_ring_and_counted(page):
    assert np.flatnonzero(page.view.points.flagged).tolist() == FLAGGED[0]
    rings = _rings(page.view)
    assert [i for i, c in enumerate(rings) if c == FLAGGED_RGB] == FLAGGED[0]
    assert FLAGGED_RGB != UNSTABLE_RGB
    assert "4 flagged" in page.badge()
    text = "<br>".join(page.presenter.describe(9))
    assert "flagged: 3 residual outliers" in text
    assert "flagged residual outlier" in text
    keys = page.findChildren(type(page.info))
    assert any("Red rings" in k.text() and "flagged" in k.text() for k in keys)


def test_filter_images_with_flagged_points(page, ctx):
    i = page.filter.findData("flagged")
    assert i >= 0 and page.filter.itemText(i) == "show: images with flagged points"
    page.filter.setCurrentIndex(i)
    ids = ctx.state.matches.ids()
    assert page.thumbs.visible_ids() == [ids[0], ids[2]]
    ctx.state.calibrations.clear()
    ctx.state.choose(None)
    assert page.thumbs.visible_ids() == []


def test_next_flagged_steps_through_this_image(page, qtbot):
    assert page.next_flagged_btn.isEnabled()
    seen = []
    for _ in range(4):
        page.next_flagged_btn.click()
        seen.append(page.view.selected_point())
    assert seen == [3, 9, 30, 3]
    assert page.step_flagged(-1) == 30
    (x0, x1), (y0, y1) = page.view.vb.viewRange()
    u, v = page.presenter.image().pixels[30]
    assert abs((x0 + x1) / 2 - u) < 1 and abs((y0 + y1) / 2 - v) < 1
    page.show_image(page.ctx.state.matches.ids()[1])
    assert not page.next_flagged_btn.isEnabled() and page.step_flagged(1) is None


def test_colour_by_residual_has_a_colour_bar(page):
    assert page.colorbar.isHidden()
    page.color_by.setCurrentIndex(page.color_by.findData("residual"))
    assert not page.colorbar.isHidden()
    res = page.presenter.residuals(page.presenter.current)
    vmax = residual_vmax(res)
    assert page.colorbar.vmax == pytest.approx(vmax)
    assert page.colorbar.labels()[0] == "0" and page.colorbar.labels()[-1].endswith(" px")
    page.color_by.setCurrentIndex(page.color_by.findData("status"))
    assert page.colorbar.isHidden()


def test_rms_figures_say_what_they_are(page):
    text = "<br>".join(page.presenter.describe(None))
    n0 = len(page.presenter.image())
    with_out = np.sqrt((3 * 3.0 ** 2 + (n0 - 3) * 0.2 ** 2) / n0)
    assert "residuals under pinhole</b> (the model in use)" in text
    assert f"this image: RMS 0.200 px without its 3 flagged, {with_out:.3f} px with them" in text
    assert "all 6 images, flagged left out: RMS 0.200 px" in text


def test_other_models_figures_are_named_apart(page, ctx):
    other = _calibration(ctx.state.matches)
    ctx.state.set_calibration("generic-central", other)
    assert ctx.state.chosen == "pinhole"
    text = "<br>".join(page.presenter.describe(None))
    assert "other models, all images (not drawn): generic-central 0.200 px (4 flagged)" in text
