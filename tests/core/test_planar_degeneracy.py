"""Each degenerate configuration named by docs/algorithms.md (§2.4, §10.2, §10.4) gives its
error or warning — never a silent wrong answer."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from core.calib import (DegenerateConfiguration, axial_3d, axial_planar,
                        axial_planar_two_views, central_3d, central_planar, noncentral_3d,
                        noncentral_planar)
from core.sim.truth import grid_pose, make_truth, pose_errors


def rz(deg):
    return Rotation.from_euler("z", deg, degrees=True).as_matrix()


def poses(kind):
    R0, t0 = grid_pose(np.random.default_rng(0), 3.0)
    if kind == "translation":
        return [(R0, t0), (R0, t0 + [0.3, 0.1, 1.0]), (R0, t0 + [-0.2, 0.3, 2.0])]
    if kind == "parallel":
        return [(R0, t0), (R0 @ rz(30), t0 + [0.3, 0.1, 1.0]),
                (R0 @ rz(-50), t0 + [-0.2, 0.3, 2.0])]
    if kind == "parallel12":                     # grids 1 and 2 parallel to each other only
        T = Rotation.from_rotvec([0.3, 0, 0]).as_matrix()
        return [(R0, t0), (T @ R0 @ rz(30), t0 + [0.3, 0.1, 1.0]),
                (T @ R0 @ rz(-50), t0 + [-0.2, 0.3, 2.0])]
    if kind == "inplane":
        return [(R0, t0), (R0 @ rz(30), t0 + R0 @ [0.3, 0.1, 0]),
                (R0 @ rz(-50), t0 + R0 @ [-0.2, 0.3, 0])]
    if kind == "nearly_parallel":
        tilt = [Rotation.from_rotvec(v).as_matrix() for v in ([0.01, 0, 0], [0, 0.015, 0])]
        return [(R0, t0), (tilt[0] @ R0 @ rz(30), t0 + [0.3, 0.1, 1.0]),
                (tilt[1] @ R0 @ rz(-50), t0 + [-0.2, 0.3, 2.0])]
    if kind == "rotation":
        Rs = [Rotation.from_rotvec(v).as_matrix() for v in ([0.2, 0.1, 0.05], [-0.1, 0.25, -0.1])]
        return [(R0, t0)] + [(Q @ R0, Q @ t0) for Q in Rs]
    raise ValueError(kind)


@pytest.mark.parametrize("solver,camera", [(noncentral_planar, "rig"), (axial_planar, "axial")])
@pytest.mark.parametrize("motion", ["translation", "parallel", "parallel12"])
def test_parallel_grids_and_pure_translation_refused(solver, camera, motion):
    tr = make_truth(camera, n=150, seed=1, poses=poses(motion))
    with pytest.raises(DegenerateConfiguration, match="parallel.*normal is not determined"):
        solver(*tr.Q)


@pytest.mark.parametrize("motion", ["translation", "parallel"])
def test_central_parallel_grids_refused(motion):
    tr = make_truth("central", n=150, seed=1, poses=poses(motion))
    with pytest.raises(DegenerateConfiguration, match="parallel"):
        central_planar(list(tr.Q))


@pytest.mark.parametrize("solver,camera", [(noncentral_planar, "rig"), (axial_planar, "axial"),
                                           (central_planar, "central")])
def test_inplane_motion_refused(solver, camera):
    tr = make_truth(camera, n=150, seed=1, poses=poses("inplane"))
    args = [list(tr.Q)] if solver is central_planar else tr.Q
    with pytest.raises(DegenerateConfiguration, match="within its own plane"):
        solver(*args)


@pytest.mark.parametrize("solver,camera", [(noncentral_planar, "rig"), (axial_planar, "axial"),
                                           (central_planar, "central")])
def test_nearly_parallel_grids_warned(solver, camera):
    tr = make_truth(camera, n=150, seed=1, poses=poses("nearly_parallel"))
    res = solver(list(tr.Q)) if solver is central_planar else solver(*tr.Q)
    assert any("nearly parallel" in w for w in res.warnings)
    assert max(pose_errors(res.R, res.t, tr.R, tr.t)) < 1e-6      # still exact without noise


@pytest.mark.parametrize("solver,camera", [(noncentral_planar, "rig"), (central_planar, "central")])
def test_pure_rotation_warned(solver, camera):
    tr = make_truth(camera, n=150, seed=1, poses=poses("rotation"))
    res = solver(list(tr.Q)) if solver is central_planar else solver(*tr.Q)
    assert any("only rotate about one point" in w for w in res.warnings)


@pytest.mark.parametrize("solver,n,planar,K", [
    (noncentral_planar, 10, True, 3), (axial_planar, 11, True, 3), (noncentral_3d, 26, False, 3),
    (axial_3d, 14, False, 3), (central_3d, 9, False, 2)])
def test_too_few_common_points(solver, n, planar, K):
    cam = {noncentral_planar: "rig", axial_planar: "axial", noncentral_3d: "rig",
           axial_3d: "axial", central_3d: "central"}[solver]
    tr = make_truth(cam, K=K, n=n, planar=planar, seed=2)
    with pytest.raises(DegenerateConfiguration, match="pixels common"):
        solver(*tr.Q)


def test_central_planar_needs_three_grids():
    tr = make_truth("central", K=2, n=100, seed=0)
    with pytest.raises(DegenerateConfiguration, match="at least 3"):
        central_planar(list(tr.Q))


def test_central_planar_grid_without_overlap_gets_nan_pose():
    tr = make_truth("central", K=4, n=150, seed=0)
    Q = tr.Q.copy()
    Q[3, :148] = np.nan                          # grid 3 shares 2 pixels with grid 0
    res = central_planar(list(Q))
    assert np.isnan(res.R[3]).all() and np.isnan(res.t[3]).all()
    assert any("grid 3 shares 2 pixels" in w for w in res.warnings)
    assert max(pose_errors(res.R[:3], res.t[:3], tr.R[:3], tr.t[:3])) < 1e-9


def test_axial_two_planar_views_refused():
    tr = make_truth("axial", K=2, n=100, seed=0)
    with pytest.raises(DegenerateConfiguration, match="7 dof.*10 unknowns"):
        axial_planar_two_views(*tr.Q)


@pytest.mark.parametrize("solver,camera,verdict", [
    (noncentral_planar, "central", "data look central"),
    (noncentral_planar, "axial", "data look axial"),
    (noncentral_planar, "stereo", "data look axial"),
    (axial_planar, "central", "data look central"),
])
def test_nullity_above_one_names_the_simpler_model(solver, camera, verdict):
    tr = make_truth(camera, n=150, seed=4)
    with pytest.raises(DegenerateConfiguration, match=verdict):
        solver(*tr.Q)


@pytest.mark.parametrize("solver,camera,planar", [
    (central_planar, "rig", True), (central_3d, "noncentral", False),
    (axial_3d, "noncentral", False)])
def test_data_of_a_more_general_kind_flagged(solver, camera, planar):
    """Non-central data in a central/axial solver: no exact solution ("NS" of thesis Table A.1)."""
    tr = make_truth(camera, K=3, n=150, planar=planar, seed=5)
    args = [list(tr.Q)] if solver is central_planar else tr.Q[:2] if solver is central_3d else tr.Q
    try:
        res = solver(*args)
    except DegenerateConfiguration:
        return
    assert any("fit the" in w and "poorly" in w for w in res.warnings)


def test_grazing_reference_grid_warned():
    rng = np.random.default_rng(3)
    R0 = Rotation.from_rotvec([np.radians(87), 0, 0]).as_matrix() @ Rotation.from_euler(
        "x", np.pi).as_matrix()
    ps = [(R0, np.array([0.0, 0.0, 4.0]))] + [grid_pose(rng, d) for d in (3.0, 5.0)]
    tr = make_truth("central", n=200, seed=3, poses=ps, half_fov_deg=20)
    tr.Q[~np.isfinite(tr.Q)] = np.nan
    res = central_planar(list(tr.Q))
    assert any("grazing" in w for w in res.warnings)


def test_planar_data_rejected_by_3d_solver():
    tr = make_truth("rig", n=100, planar=True, seed=0)
    with pytest.raises(DegenerateConfiguration, match="coplanar"):
        noncentral_3d(*tr.Q)
