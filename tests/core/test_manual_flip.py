"""Manual side flips and the mirror option of the generic calibration (docs/algorithms.md §3.3
step 5, §13 row 7, §1 "Mirror ambiguity"): core.calib.chain.calibrate_generic(flips=, mirror=).

Noise-free dense central scene: the automatic solution is exact, so a flipped grid must
be exactly that solution's pose reflected through the centre (its points on the other
half-ray of their pixels' rays), and the mirrored solution exactly the reflection of
every pose through the reference grid's plane, still fitting every ray exactly.
"""
from __future__ import annotations

import numpy as np
import pytest

from core.calib.chain import SIDE_FLIP, CalibrationError, calibrate_generic
from core.sim.scenes import dense_scene

M = np.diag([1.0, 1.0, -1.0])


@pytest.fixture(scope="module")
def scene():
    ms, _ = dense_scene("pinhole", K=6, seed=0)
    return ms, calibrate_generic(ms, "central")


def pose(cal, iid):
    j = cal.image_ids.index(iid)
    return cal.R[j], cal.t[j]


def mapped(cal, ms, iid):
    R, t = pose(cal, iid)
    return ms[iid].points @ R.T + t


def depths(cal, ms, iid, model):
    """(X − O)·d of grid iid's points (under ``cal``) along ``model``'s ray of their pixel."""
    index = {tuple(p): i for i, p in enumerate(np.round(np.asarray(model.pixels), 6))}
    rows = np.array([index.get(tuple(p), -1) for p in np.round(ms[iid].pixels, 6)])
    on = rows >= 0
    X = mapped(cal, ms, iid)[on]
    return np.einsum("ij,ij->i", X - model.center, np.asarray(model.directions)[rows[on]])


def test_automatic_solution_is_exact(scene):
    ms, auto = scene
    assert auto.info["flipped"] == [] and auto.info["mirror"] is False
    for iid in auto.image_ids:
        assert np.nanmax(auto.ray_point[iid]) < 1e-9
        assert depths(auto, ms, iid, auto.model).min() > 0


@pytest.mark.parametrize("which", ["chained", "initial"])
def test_flip_puts_the_grid_on_the_other_half_ray(scene, which):
    ms, auto = scene
    init = auto.steps[0].image_ids
    g = next(i for i in auto.image_ids[1:] if (i in init) == (which == "initial"))
    cal = calibrate_generic(ms, "central", flips=(g,))
    O = auto.model.center
    assert np.allclose(cal.model.center, O, atol=1e-9)
    # exactly the automatic pose reflected through O: every point to 2O − X
    assert np.allclose(mapped(cal, ms, g), 2 * O - mapped(auto, ms, g), atol=1e-8)
    d = depths(cal, ms, g, auto.model)
    assert (d < 0).all() and d.max() < -1.0          # behind the centre along the true rays
    for other in auto.image_ids:
        if other != g:
            assert np.allclose(mapped(cal, ms, other), mapped(auto, ms, other), atol=1e-8)
    # recorded: info, the step that posed it, a warning; the points behind are not projected
    assert cal.info["flipped"] == [g]
    step = next(s for s in cal.steps if g in s.image_ids and s.action in ("init", "add"))
    assert f"side flipped by the user: {g}" in step.message
    assert any("forced" in w and g in w for w in cal.warnings)
    assert cal.info["n_not_projected"] > 0 and auto.info["n_not_projected"] == 0
    # flipping it back (reflecting again through O) is the exact automatic pose
    R, t = pose(cal, g)
    Ra, ta = pose(auto, g)
    assert np.allclose(R @ SIDE_FLIP, Ra, atol=1e-9) and np.allclose(2 * O - t, ta, atol=1e-8)
    back = calibrate_generic(ms, "central", flips=())
    assert back.info["flipped"] == []
    assert np.allclose(mapped(back, ms, g), mapped(auto, ms, g), atol=1e-9)
    assert max(np.nanmax(back.ray_point[i]) for i in back.image_ids) < 1e-9


def test_flipping_the_reference_flips_every_other_grid(scene):
    ms, auto = scene
    ref = auto.info["reference"]
    cal = calibrate_generic(ms, "central", flips=(ref,))
    R, t = pose(cal, ref)
    assert np.allclose(R, np.eye(3)) and np.allclose(t, 0)
    O = auto.model.center
    assert sorted(cal.info["flipped"]) == sorted(i for i in auto.image_ids if i != ref)
    assert cal.info["flips_requested"] == [ref]
    for iid in auto.image_ids[1:]:
        assert np.allclose(mapped(cal, ms, iid), 2 * O - mapped(auto, ms, iid), atol=1e-8)


def test_mirror_reflects_through_the_reference_plane(scene):
    ms, auto = scene
    cal = calibrate_generic(ms, "central", mirror=True)
    assert cal.image_ids == auto.image_ids and cal.info["mirror"] is True
    assert np.allclose(cal.R, M @ auto.R @ M, atol=1e-9)
    assert np.allclose(cal.t, auto.t @ M, atol=1e-8)
    assert np.allclose(cal.R[0], np.eye(3)) and np.allclose(cal.t[0], 0)
    assert np.allclose(cal.model.center, auto.model.center @ M, atol=1e-9)
    assert auto.model.center[2] > 1.0 and cal.model.center[2] < -1.0   # −z side of grid 0
    assert np.allclose(cal.model.directions, np.asarray(auto.model.directions) @ M, atol=1e-9)
    for iid in cal.image_ids:
        assert np.nanmax(cal.ray_point[iid]) < 1e-9
        assert np.nanmax(np.abs(cal.residuals_px[iid])) < 1e-4
    assert any("-z side" in w for w in cal.warnings)
    assert not any("+z side" in w for w in cal.warnings)


def test_unknown_flip_is_a_one_line_error(scene):
    ms, _ = scene
    with pytest.raises(CalibrationError, match="cannot flip unknown image"):
        calibrate_generic(ms, "central", flips=("nope",))
