"""Ground-truth flow curves (core.sim.flow_truth): hops are exact rotations, translation
curves are coplanar with the motion, for every central camera type."""
import math

import numpy as np
import pytest

from core.geometry import unit
from core.models.base import ModelError
from core.sim import make_camera
from core.sim.flow_truth import meridian, rotation_flow, translation_flow

TYPES = ["pinhole", "fisheye", "parabolic", "hyperbolic"]


def _rays(cam, px):
    return unit(cam.unproject(px)[1])


@pytest.mark.parametrize("typ", TYPES)
def test_rotation_hops_turn_by_theta_about_the_axis(typ):
    cam = make_camera(typ, seed=2)
    axis = unit(np.array([0.1, -0.05, 1.0]))
    th = math.radians(7.0)
    rot = rotation_flow(cam, axis, th, meridian(axis, np.radians([3, 9, 15, 60]), (1, 0, 0)))
    assert rot.kind == "rotation" and rot.theta == pytest.approx(th)
    assert np.allclose(_rays(cam, rot.centre[None])[0], axis, atol=1e-9)
    assert any(c.closed for c in rot.curves)
    for c in rot.curves:
        d = _rays(cam, c.pixels)
        cone = d @ axis
        assert np.ptp(cone) < 1e-9                                   # one cone per chain
        a, b = d[:-1] - cone[0] * axis, d[1:] - cone[0] * axis
        ang = np.arctan2(np.einsum("ij,ij->i", np.cross(a, b), np.broadcast_to(axis, a.shape)),
                         np.einsum("ij,ij->i", a, b))
        assert np.allclose(ang, th, atol=1e-8)                       # +θ per hop
        if c.closed:
            assert c.hop_count == pytest.approx(2 * math.pi / th)
            assert len(c.pixels) == math.ceil(2 * math.pi / th)


@pytest.mark.parametrize("typ", TYPES)
def test_translation_curves_lie_in_planes_through_the_motion(typ):
    cam = make_camera(typ, seed=3)
    t = unit(np.array([1.0, 0.2, 0.1]))
    through = meridian((0, 0, 1), np.radians([-20, -5, 10, 20]), (0, 1, 0))
    tr = translation_flow(cam, t, through, noise_px=0.0)
    assert len(tr.curves) == 4 and tr.kind == "translation"
    for c, y in zip(tr.curves, through):
        d = _rays(cam, c.pixels)
        n = unit(np.cross(t, y))
        assert np.abs(d @ n).max() < 1e-9
        psi = np.arctan2(d @ unit(y - (y @ t) * t), d @ t)
        assert (np.diff(psi) > 0).all() and (psi > 0).all()          # FOE outwards, one half plane
    if tr.centre is not None:
        assert np.allclose(_rays(cam, tr.centre[None])[0], t, atol=1e-9)


def test_noise_is_added_with_the_given_sigma():
    cam = make_camera("pinhole", seed=0)
    axis = (0.0, 0.0, 1.0)
    starts = meridian(axis, np.radians(np.arange(3, 25, 2.0)), (1, 0, 0))
    clean = rotation_flow(cam, axis, 0.1, starts)
    noisy = rotation_flow(cam, axis, 0.1, starts, noise_px=0.5, seed=1)
    e = np.concatenate([a.pixels - b.pixels for a, b in zip(noisy.curves, clean.curves)])
    assert 0.4 < e.std() < 0.6


def test_bad_input_is_refused():
    cam = make_camera("pinhole")
    with pytest.raises(ModelError, match="angle per hop"):
        rotation_flow(cam, (0, 0, 1), 0.0, [(0.1, 0, 1)])
    with pytest.raises(ModelError, match="parallel"):
        translation_flow(cam, (0, 0, 1), [(0, 0, 2)])
    with pytest.raises(ModelError, match="central"):
        rotation_flow(make_camera("stereo"), (0, 0, 1), 0.1, [(0.1, 0, 1)])
