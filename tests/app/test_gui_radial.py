"""Step "Radial self-calibration": the simulated demo self-calibrated in the worker (the
true centre found, circles with inliers drawn, K's spectrum, the heat map and the radius
profile shown), a dragged centre re-calibrated there, Cancel, and bad input refused
with its reason. Run / Cancel / progress are the shared RunControl bound to the
presenter's JobControl."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from core.sim.plane_views import radial_camera, true_cones  # noqa: E402


@pytest.fixture
def page(win):
    p = win.page["radial"]
    assert not p.showing_content() and "simulated demo" in p.empty_label.text()
    win.go_to("radial")
    p.presenter.load_demo()
    assert p.showing_content()
    return p


def run(page, qtbot):
    rc = page.run_control
    rc.run_btn.click()
    assert rc.cancel_btn.isEnabled() and not rc.run_btn.isEnabled()   # the work runs in the pool
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=300_000)
    assert rc.run_btn.isEnabled() and not rc.cancel_btn.isEnabled()


def test_demo_is_self_calibrated_in_the_background(page, qtbot, win):
    run(page, qtbot)
    res = page.presenter.result
    assert res is not None and not win.messages
    cam, fr = radial_camera("fisheye", (640, 480), (3.0, -2.0))
    # the default (transfer) search ends in a free refinement with a smooth 16-knot
    # profile: exact matches, so the centre is off by its interpolation error only
    # (measured 2e-4 px; the thesis's azimuth grid lands on the lattice point exactly)
    assert np.abs(res.fit.centre - fr.centre).max() < 0.01
    # the default output is the refinement's profile: its knots may run past the camera's
    # field (85°), where there is no true cone
    assert res.fit.refinement is not None
    r_true, _ = true_cones(cam, fr, res.fit.profile.radii_px)
    seen = np.isfinite(r_true)
    assert seen.sum() >= 10
    est, r_true = res.fit.profile.r[seen], r_true[seen]
    s = (est @ r_true) / (est @ est)
    err = np.degrees(np.arctan(s * est) - np.arctan(r_true))
    assert np.abs(err).max() < 1e-3                             # measured 6e-5°
    assert "±" in page.summary.text()                           # the centre's standard error
    assert len(page.canvas.lines) >= 4                          # distortion circles drawn
    assert len(page.scatter_in.data) > 50                       # their RANSAC inliers
    assert page.centre.isVisible()
    assert page.heat_img.image is not None and min(page.heat_img.image.shape) >= 5   # moved grids: more
    assert not any("did not converge" in w for w in res.warnings)
    assert "rank 1" in page.verdict.text()
    assert len(page.profile.getPlotItem().listDataItems()) == 1
    assert "circles" in page.badge()


def test_joint_refinement_is_the_default_and_reported(page, qtbot):
    assert page.refine.isChecked() and page.presenter.refine      # the default output: refined
    run(page, qtbot)
    fit = page.presenter.result.fit
    cam, fr = radial_camera("fisheye", (640, 480), (3.0, -2.0))
    # exact matches: the refinement's smooth profile (16 knots) leaves only its
    # interpolation error
    assert fit.refinement is not None and np.abs(fit.centre - fr.centre).max() < 0.01
    assert "refined on" in page.summary.text()


def test_dragged_centre_is_recalibrated_there(page, qtbot):
    run(page, qtbot)
    c = page.presenter.result.fit.centre
    page.centre.setPos(float(c[0] + 2), float(c[1] - 1))
    page.centre.sigPositionChangeFinished.emit(page.centre)
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=120_000)
    assert np.allclose(page.presenter.result.fit.centre, c + (2, -1))
    assert page.presenter.result.search is not None             # the map is kept


def test_cancel_stops_the_search(page, qtbot, win):
    page.run_control.run_btn.click()
    page.run_control.cancel_btn.click()
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=120_000)
    assert page.presenter.result is None
    assert "cancelled" in page.summary.text()
    assert not [m for level, m in win.messages if level == "error"]    # no error box
    assert page.run_control.run_btn.isEnabled()


def test_images_of_different_sizes_are_refused_with_the_reason(win, qtbot, tmp_path):
    import cv2

    page = win.page["radial"]
    win.go_to("radial")
    rng = np.random.default_rng(0)
    paths = []
    for k, (w, h) in enumerate(((160, 120), (200, 150))):
        paths.append(str(tmp_path / f"v{k}.png"))
        cv2.imwrite(paths[-1], rng.integers(0, 255, (h, w), dtype=np.uint8))
    page.presenter.use_images(paths)
    assert page.showing_content()
    page.run_control.run_btn.click()
    qtbot.waitUntil(lambda: page.presenter.job is None, timeout=60_000)
    assert page.presenter.result is None
    errors = [m for level, m in win.messages if level == "error"]
    assert len(errors) == 1 and "differ in size" in errors[0] and "\n" not in errors[0]
    assert "differ in size" in page.summary.text()


def test_noncentral_sphere_shows_rank_two_and_the_vertex_profile(win, qtbot):
    """A spherical mirror (simulated, exact-circle matches): the non-central model gives
    K of rank 2, exact slopes r/d, and the page plots d(r̆) beside r(r̆)."""
    from core.sim.plane_views import circle_scene, render_plane

    cam, fr, views, pairs = circle_scene("sphere", step=24.0)
    page = win.page["radial"]
    win.go_to("radial")
    p = page.presenter
    p.image, p.pairs, p.result, p.source = render_plane(views, 0), list(pairs), None, "sphere"
    p.changed.emit()
    page.kind.setCurrentText("noncentral")
    c = fr.centre
    p.set_centre(float(c[0]), float(c[1]))         # at the true centre: no search
    qtbot.waitUntil(lambda: p.job is None, timeout=300_000)
    res = p.result
    assert res is not None and not [m for level, m in win.messages if level == "error"]
    r_true, d_true = true_cones(cam, fr, res.fit.profile.radii_px)
    sl = r_true / d_true
    sign = np.sign(res.fit.profile.slope @ sl)
    assert np.abs(sign * res.fit.profile.slope - sl).max() < 1e-6 * np.abs(sl).max()
    assert "rank 2" in page.verdict.text()
    assert len(page.profile.getPlotItem().listDataItems()) == 2      # r(r̆) and d(r̆)
