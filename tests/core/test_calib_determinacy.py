"""Degenerate grid configurations of a parametric fit are reported, with the parameters
they leave undetermined (docs/algorithms.md §10.4, warnings 1, 2, 6, 14, 15) — and a
well-posed scene gets no such warning (issue #19: no confident wrong answers)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.calib.determinacy import (plane_configuration, redundancy_warning,
                                    zhang_null_parameters)
from core.calib.parametric import calibrate_parametric
from core.sim import make_camera, observe_sparse, random_poses
from core.targets import parse_target

TARGET = parse_target("chessboard:9x6:1")
SIZE = (640, 480)
SEEDS = (0, 1, 2)
NAMES = {"parallel": "parallel", "translation": "pure translation",
         "coplanar": "coplanar", "inplane": "in-plane motion"}


def fit(mode: str, seed: int):
    cam = make_camera("pinhole", image_size=SIZE, seed=seed)
    R, t = random_poses(cam, TARGET.points, 6, seed=seed + 1, mode=mode)
    sc = observe_sparse(cam, TARGET.ids, TARGET.points, R, t, noise_px=0.3, seed=seed + 2,
                        target=TARGET.spec)
    return cam, R, t, calibrate_parametric(sc.matches, "pinhole", image_size=SIZE)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("mode", list(NAMES))
def test_degenerate_configuration_named_with_undetermined_parameters(mode, seed):
    _, R, t, cal = fit(mode, seed)
    assert plane_configuration(R, t, TARGET.points) == NAMES[mode]     # the true poses
    warn = [w for w in cal.warnings if w.startswith("degenerate configuration")]
    assert len(warn) == 1, cal.warnings
    assert NAMES[mode] in warn[0]
    free = warn[0].split("not determined")[1]
    assert "fx ±" in free and "fy ±" in free


@pytest.mark.parametrize("seed", range(4))
def test_well_posed_scene_has_no_false_alarm(seed):
    cam, R, t, cal = fit("general", seed)
    assert plane_configuration(R, t, TARGET.points) is None
    assert not [w for w in cal.warnings if "not determined" in w or "degenerate" in w
                or "per parameter" in w], cal.warnings
    assert abs(cal.model.fx / cam.fx - 1) < 0.05        # and the answer is right


def _grids(normals_deg, inplane_deg):
    """Rotations with normals tilted about x by normals_deg, turned in-plane by inplane_deg."""
    return np.array([Rotation.from_euler("x", a, degrees=True).as_matrix()
                     @ Rotation.from_euler("z", b, degrees=True).as_matrix()
                     for a, b in zip(normals_deg, inplane_deg)])


def test_zhang_null_space_of_exact_configurations():
    p = (500.0, 510.0, 320.0, 240.0)
    # parallel to the image plane: only the aspect ratio is fixed, fx, fy, cx, cy all free
    free, nullity = zhang_null_parameters(p, _grids([0, 0, 0], [0, 40, 100]))
    assert nullity == 3 and free == (0, 1, 2, 3)
    # parallel, tilted: two constraints for four unknowns
    free, nullity = zhang_null_parameters(p, _grids([35, 35, 35], [0, 40, 100]))
    assert nullity == 2 and {0, 1} <= set(free)
    # three orientations: every intrinsic determined
    R = np.array([Rotation.from_euler("xy", v, degrees=True).as_matrix()
                  for v in ([30, 0], [0, 30], [-25, -20])])
    assert zhang_null_parameters(p, R, idealise=False) == ((), 0)
    assert zhang_null_parameters(p, R)[1] == 2          # idealised onto one normal


def test_redundancy_rule():
    assert "more unknowns than data" in redundancy_warning(4482, 4779)
    assert "underestimates the noise" in redundancy_warning(6000, 4000)
    assert redundancy_warning(8000, 4000) is None


def test_generic_model_with_more_parameters_than_observations_is_warned():
    from core.calib.compare import calibrate

    cam = make_camera("pinhole", image_size=SIZE, seed=1)
    R, t = random_poses(cam, TARGET.points, 20, seed=2)
    sc = observe_sparse(cam, TARGET.ids, TARGET.points, R, t, noise_px=0.3, seed=3,
                        target=TARGET.spec)
    cal = calibrate(sc.matches, "generic-central")
    n_measured = 2 * sum(int(u.sum()) for u in cal.used.values())
    assert cal.record.n_params > n_measured          # the situation of the finding
    assert any("more unknowns than data" in w for w in cal.warnings), cal.warnings
