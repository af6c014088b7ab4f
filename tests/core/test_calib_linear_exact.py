"""Noise-free per-pixel data → exact recovery by every linear solver (docs/algorithms.md
§2–§4).

Ground truth from core/sim/truth.py (rays of central, axial, stereo, rig and
generic non-central cameras intersected with grids). Required: ray angle error
< 1e-6°, pose error < 1e-6 relative.
"""

import numpy as np
import pytest

from core.calib import (axial_3d, axial_planar, central_3d, central_planar, fit_rays,
                        noncentral_3d, noncentral_planar)
from core.calib.pixels import PixelTable
from core.sim.truth import line_distance, make_truth, pose_errors, ray_angle_deg

CASES = [
    # solver, camera kind, planar, grids
    ("noncentral_planar", "noncentral", True, 3),
    ("noncentral_planar", "rig", True, 3),
    ("noncentral_3d", "noncentral", False, 3),
    ("noncentral_3d", "rig", False, 3),
    ("central_planar", "central", True, 3),
    ("central_planar", "central", True, 5),
    ("central_3d", "central", False, 2),
    ("axial_planar", "axial", True, 3),
    ("axial_planar", "stereo", True, 3),
    ("axial_3d", "axial", False, 3),
    ("axial_3d", "stereo", False, 3),
]
SOLVERS = {"noncentral_planar": noncentral_planar, "noncentral_3d": noncentral_3d,
           "central_3d": central_3d, "axial_planar": axial_planar, "axial_3d": axial_3d}
KIND = {"noncentral": "noncentral", "rig": "noncentral", "central": "central",
        "axial": "axial", "stereo": "axial"}


def solve(method, Q):
    if method == "central_planar":
        return central_planar(list(Q))
    return SOLVERS[method](*Q)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("method,camera,planar,K", CASES)
def test_exact_recovery(method, camera, planar, K, seed):
    tr = make_truth(camera, K=K, n=150, planar=planar, seed=seed)
    res = solve(method, tr.Q)
    assert res.kind == KIND[camera]
    assert res.nullity == 1
    np.testing.assert_allclose(res.R[0], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(res.t[0], 0.0, atol=1e-12)
    rot, trans = pose_errors(res.R, res.t, tr.R, tr.t)
    assert rot < 1e-6 and trans < 1e-6
    for R in res.R:
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) > 0
    scene = np.ptp(tr.Q.reshape(-1, 3), axis=0).max()
    assert res.residual_rms < 1e-9 * scene
    if res.kind == "central":
        np.testing.assert_allclose(res.center, tr.center, atol=1e-7 * scene)
    if res.kind == "axial":
        assert abs(abs(res.axis_dir @ tr.axis_dir) - 1) < 1e-12
        w = res.axis_point - tr.axis_point
        assert np.linalg.norm(w - (w @ tr.axis_dir) * tr.axis_dir) < 1e-7 * scene
    # rays from the recovered poses
    table = PixelTable(np.zeros((tr.Q.shape[1], 2)), tr.Q, np.zeros(tr.Q.shape[:2], bool),
                       np.array([f"g{k}" for k in range(K)]))
    axis = None if res.axis_point is None else (res.axis_point, res.axis_dir)
    o, d, n = fit_rays(table, res.R, res.t, res.kind, center=res.center, axis=axis)
    assert (n == K).all()
    assert ray_angle_deg(d, tr.d).max() < 1e-6             # sign-sensitive: camera → scene
    assert line_distance(o, d, tr.o).max() < 1e-7 * scene


def test_linear_result_is_frozen():
    res = noncentral_planar(*make_truth("rig", n=60, seed=3).Q)
    with pytest.raises(AttributeError):
        res.kind = "central"
