"""The board's length unit must not change a calibration: the same corners with the
target in mm and in m give the same rays, outliers and figures (up to the rounding of
iterations stopped by their count, hence a relative tolerance of 1e-4).

Before the fix (central pose's homogeneous system and ray–point refinement, the axis
fit, the bundle adjustment's damping floor, all mixing lengths with unit-free
quantities) an axial calibration of this scene gave 0.874 px in mm and 0.962 px in m."""
import numpy as np
import pytest

from core.calib.axis import fit_axis
from core.calib.chain import calibrate_generic
from core.sim.scenes import dense_scene

MM = 1e-3     # target coordinates × this: from mm to m


def in_unit(ms, scale):
    out = ms.copy()
    for im in out.images.values():
        im.points[:] *= scale
    return out


def test_the_axis_fit_is_equivariant_under_a_change_of_unit():
    """Noisy rays near an axis (the algebraic start mixes moments, in length units, with
    directions): scaling the origins scales the axis point and keeps its direction."""
    rng = np.random.default_rng(3)
    u = np.array([0.3, -0.2, 0.93]) / np.linalg.norm([0.3, -0.2, 0.93])
    a = np.array([40.0, -25.0, 10.0])
    o = a + rng.uniform(-60, 60, 40)[:, None] * u + rng.normal(0, 4.0, (40, 3))
    d = rng.normal(0, 1, (40, 3))
    for s in (MM, 1e3):
        p1, d1 = fit_axis(o, d)
        p2, d2 = fit_axis(o * s, d)
        assert abs(abs(d1 @ d2) - 1) < 1e-13
        assert np.linalg.norm(p2 / s - p1) < 1e-8 * np.linalg.norm(p1)   # 1.5e-6 before


@pytest.fixture(scope="module")
def stereo():
    return dense_scene("stereo", K=6, seed=5, min_views=2, step=32, noise_px=0.3)[0]


def test_generic_calibration_does_not_depend_on_the_unit(stereo):
    a = calibrate_generic(stereo, "axial")
    b = calibrate_generic(in_unit(stereo, MM), "axial")
    assert len(a.model.pixels) == len(b.model.pixels) and a.n_outliers() == b.n_outliers()
    assert abs(b.rms_px() - a.rms_px()) < 1e-4 * a.rms_px()
    assert abs(b.ray_point_rms() / MM - a.ray_point_rms()) < 1e-4 * a.ray_point_rms()
