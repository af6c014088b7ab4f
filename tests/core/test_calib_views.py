"""The figures behind the workbench's diagnostic views (core.calib.intrinsics,
core.calib.imagemaps) against simulator truth."""
import numpy as np
import pytest

from core.calib.errors import CalibrationError
from core.calib.imagemaps import binned_residuals, coverage, projection_difference
from core.calib.intrinsics import (generic_summary, parameter_table, per_image_rms,
                                   worst_images)
from core.calib.parametric import calibrate_parametric
from core.models import GenericModel
from core.models.pinhole import PinholeModel
from core.sim import make_camera
from core.sim.scenes import random_board_scene


def scene(camera, n_grids, noise=0.0, seed=0):
    return random_board_scene(camera, n_grids, noise, seed)[0]


def test_parameters_exact_without_noise_and_standard_errors_vanish():
    cam = make_camera("pinhole", seed=3)
    cal = calibrate_parametric(scene(cam, 8, seed=3), "pinhole")
    rows = parameter_table(cal)
    assert [r.name for r in rows] == list(cam.param_names)
    for r, want in zip(rows, cam.params()):
        assert r.value == pytest.approx(want, rel=1e-6, abs=1e-7)
        assert r.std < 1e-5 * max(1.0, abs(want))


@pytest.mark.parametrize("seed", [1, 2, 5])
def test_standard_errors_cover_the_true_parameters_under_noise(seed):
    """With 0.3 px noise the errors are a few standard errors at most, and the standard
    errors are of the size the noise implies (not zero, not huge)."""
    cam = make_camera("pinhole", seed=seed)
    cal = calibrate_parametric(scene(cam, 10, noise=0.3, seed=seed), "pinhole")
    rows = parameter_table(cal)
    z = np.array([(r.value - w) / r.std for r, w in zip(rows, cam.params())])
    assert np.all(np.abs(z) < 4.5), z
    fx = rows[0]
    assert 1e-4 * fx.value < fx.std < 1e-2 * fx.value


def test_worst_images_and_per_image_rms():
    cam = make_camera("pinhole", seed=0)
    ms = scene(cam, 6, noise=0.1, seed=0)
    bad = ms["grid02"]
    bad.pixels[:] += np.random.default_rng(0).normal(0, 3.0, bad.pixels.shape)
    cal = calibrate_parametric(ms, "pinhole")
    rms = per_image_rms(cal)
    assert set(rms) == set(ms.ids())
    assert rms["grid02"] == pytest.approx(cal.rms_px(image_ids=["grid02"]))
    assert max(rms, key=rms.get) == "grid02"
    others = max(v for k, v in rms.items() if k != "grid02")
    assert worst_images(rms, (others + rms["grid02"]) / 2) == ["grid02"]
    assert worst_images(rms, 0.0)[0] == "grid02" and len(worst_images(rms, 0.0)) == 6
    with pytest.raises(CalibrationError, match="threshold"):
        worst_images(rms, -1.0)


def test_generic_summary_of_a_fisheye_ray_table():
    cam = make_camera("fisheye", seed=0)       # 200° image circle
    uu, vv = np.meshgrid(np.arange(4, 640, 8.0), np.arange(4, 480, 8.0))
    pix = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = cam.unproject(pix)
    ok = np.isfinite(d).all(axis=1)
    g = GenericModel(pix[ok], o[ok], d[ok], cam.image_size, kind="central", center=np.zeros(3))
    s = generic_summary(g)
    assert s.kind == "central" and s.n_rays == ok.sum()
    assert np.allclose(s.center, 0)
    assert 185 < s.fov_deg < 205
    assert s.area_fraction == pytest.approx(ok.mean(), abs=0.03)
    with pytest.raises(CalibrationError, match="parameter"):
        parameter_table(type("C", (), {"model": g, "record": None})())


def test_binned_residuals_recover_a_smooth_bias_and_average_noise():
    rng = np.random.default_rng(4)
    p = rng.uniform([-0.5, -0.5], [639.5, 479.5], (20000, 2))
    bias = np.column_stack([(p[:, 0] - 320) / 320, -(p[:, 1] - 240) / 480])
    b0 = binned_residuals(p, bias, (640, 480), cell_px=80)
    b = binned_residuals(p, bias + rng.normal(0, 0.5, p.shape), (640, 480), cell_px=80)
    assert b.mean.shape == (6, 8, 2) and b.count.sum() == len(p)
    uc, vc = b.grid.centres()
    want = np.stack(np.broadcast_arrays(((uc - 320) / 320)[None, :],
                                        (-(vc - 240) / 480)[:, None]), axis=-1)
    assert np.abs(b0.mean - want).max() < 0.05     # exact up to the spread inside a cell
    assert np.abs(b.mean - want).max() < 0.15      # 0.5 px noise averaged over ~400 points
    sparse = binned_residuals(p[:2], bias[:2], (640, 480), cell_px=80, min_count=3)
    assert np.isnan(sparse.mean).all()


def test_coverage_warns_about_the_corners_no_detection_reaches():
    rng = np.random.default_rng(1)
    centre = rng.uniform([200, 150], [440, 330], (500, 2))
    c = coverage(centre, (640, 480), cell_px=40)
    assert c.counts.sum() == 500 and c.empty_corners() == ["top-left", "top-right",
                                                            "bottom-left", "bottom-right"]
    assert c.warning.startswith("no observations near the corners")
    full = coverage(np.vstack([centre, [[5, 5], [630, 5], [5, 470], [630, 470]]]), (640, 480))
    assert full.warning is None and full.covered > c.covered
    with pytest.raises(CalibrationError, match="cell size"):
        coverage(centre, (640, 480), cell_px=0)


def test_difference_map_zero_for_a_rotated_copy_and_linear_for_a_focal_change():
    cam = make_camera("fisheye", seed=2)
    uu, vv = np.meshgrid(np.arange(2, 640, 4.0), np.arange(2, 480, 4.0))
    pix = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = cam.unproject(pix)
    ok = np.isfinite(d).all(axis=1)
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]) @ np.array(
        [[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    g = GenericModel(pix[ok], o[ok], d[ok] @ R.T, cam.image_size, kind="central", center=np.zeros(3))
    diff = projection_difference(cam, g, step=40)
    assert np.allclose(diff.rotation, R, atol=1e-4)
    assert np.nanmax(diff.diff_px) < 0.05 and np.isfinite(diff.diff_px).mean() > 0.5
    M = np.diag([1.0, 1.0, -1.0]) @ R                # a mirror-image solution
    gm = GenericModel(pix[ok], o[ok], d[ok] @ M.T, cam.image_size, kind="central", center=np.zeros(3))
    dm = projection_difference(cam, gm, step=40)
    assert np.allclose(dm.rotation, M, atol=1e-4) and np.nanmax(dm.diff_px) < 0.05
    a = PinholeModel(fx=400, fy=400, cx=320, cy=240, image_size=(640, 480))
    b = PinholeModel(fx=404, fy=404, cx=320, cy=240, image_size=(640, 480))
    dd = projection_difference(a, b, step=32)
    r = np.hypot(*np.meshgrid(dd.u - 320, dd.v - 240))
    assert np.allclose(dd.diff_px, 0.01 * r, atol=1e-6)
    with pytest.raises(CalibrationError, match="image sizes"):
        projection_difference(a, PinholeModel(fx=400, fy=400, cx=0, cy=0, image_size=(64, 48)))


def test_calibrated_outline_encloses_the_fisheye_image_circle():
    from core.calib.imagemaps import calibrated_outline
    cam = make_camera("fisheye", seed=0)
    uu, vv = np.meshgrid(np.arange(4, 640, 8.0), np.arange(4, 480, 8.0))
    pix = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = cam.unproject(pix)
    ok = np.isfinite(d).all(axis=1)
    g = GenericModel(pix[ok], o[ok], d[ok], cam.image_size, kind="central", center=np.zeros(3))
    frac, lines = calibrated_outline(g, step=8)
    assert frac == pytest.approx(ok.mean(), abs=0.03) and len(lines) == 1
    r = np.linalg.norm(lines[0] - lines[0].mean(axis=0), axis=1)
    assert r.std() < 0.05 * r.mean()                  # a circle
    assert calibrated_outline(PinholeModel(fx=400, fy=400, cx=320, cy=240, image_size=(640, 480)))[0] == 1.0


def test_frustum_rays_pass_through_the_image_border_and_board_frame_inverts_the_pose():
    from core.calib.frustum import frustum, into_frame
    cam = PinholeModel(fx=400, fy=400, cx=319.5, cy=239.5, image_size=(640, 480))
    o, e = frustum(cam, depth=2.0)
    assert len(o) >= 4 and np.allclose(o, 0)
    assert np.allclose(np.linalg.norm(e, axis=1), 2.0)
    q = cam.project(e)
    on_border = np.minimum.reduce([q[:, 0], 639 - q[:, 0], q[:, 1], 479 - q[:, 1]])
    assert np.all(np.abs(on_border) < 8.5)          # within a sample step of the border
    R = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    t = np.array([0.1, -0.2, 1.5])
    X = np.random.default_rng(0).normal(size=(10, 3))
    assert np.allclose(into_frame(X @ R.T + t, R, t), X)
    with pytest.raises(CalibrationError, match="depth"):
        frustum(cam, depth=0)
