"""Planar mirror ambiguity (docs/algorithms.md §1) and the per-grid side ambiguity
(docs/algorithms.md §3.3 step 5).

With planar grids only, reflecting the solution through grid 0's plane is another
exact solution; Raycal's convention is "camera on the +z side of grid 0" (the side
the printed face points to; the simulator shows grids from that side too).
"""

import numpy as np
import pytest

from core.calib import axial_planar, central_planar, noncentral_planar
from core.calib.linear_base import MIRROR_NOTE, mirror_poses, rays_reference_point
from core.calib.ransac import linear_residuals
from core.sim.truth import make_truth, pose_errors

SOLVERS = [(central_planar, "central"), (noncentral_planar, "rig"), (axial_planar, "stereo")]


def run(solver, Q):
    return solver(list(Q)) if solver is central_planar else solver(*Q)


@pytest.mark.parametrize("solver,camera", SOLVERS)
def test_mirrored_solution_fits_the_data_equally(solver, camera):
    tr = make_truth(camera, K=3, n=150, seed=7)
    res = run(solver, tr.Q)
    Rm, tm = mirror_poses(res.R, res.t)
    for k in range(3):
        assert np.linalg.det(Rm[k]) > 0
    mirrored = res.__class__(**{**res.__dict__, "R": Rm, "t": tm,
                                "center": None if res.center is None else res.center * [1, 1, -1],
                                "axis_point": None if res.axis_point is None
                                else res.axis_point * [1, 1, -1],
                                "axis_dir": None if res.axis_dir is None
                                else res.axis_dir * [1, 1, -1]})
    scene = np.ptp(tr.Q.reshape(-1, 3), axis=0).max()
    assert np.nanmax(linear_residuals(res, list(tr.Q))) < 1e-9 * scene
    assert np.nanmax(linear_residuals(mirrored, list(tr.Q))) < 1e-9 * scene
    # the mirror really is a different solution
    assert np.abs(Rm[1] - res.R[1]).max() > 1e-2


@pytest.mark.parametrize("solver,camera", SOLVERS)
def test_convention_camera_on_plus_z_side_of_grid0(solver, camera):
    tr = make_truth(camera, K=3, n=150, seed=8)
    res = run(solver, tr.Q)
    assert MIRROR_NOTE in res.warnings
    if res.center is not None:
        assert res.center[2] > 0
    else:
        ref = rays_reference_point(list(tr.Q), res.R, res.t)
        assert ref[2] > 0
    # the simulator-like truth has its camera on the +z side: the solution is the truth
    assert max(pose_errors(res.R, res.t, tr.R, tr.t)) < 1e-6


def test_same_half_ray_rule_per_grid():
    """Each grid's sign (side of O) makes both points of a shared pixel lie on one half-ray."""
    tr = make_truth("central", K=5, n=150, seed=9)
    res = central_planar(list(tr.Q))
    O = res.center
    X0 = tr.Q[0] - O
    for k in range(1, 5):
        Xk = tr.Q[k] @ res.R[k].T + res.t[k] - O
        assert (np.einsum("pi,pi->p", Xk, X0) > 0).all()
