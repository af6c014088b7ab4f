"""Every simulator camera type, per-pixel (dense) noise-free matches, 3 overlapping
grids → the linear solver of the camera's true kind recovers poses and rays exactly;
the solvers of the more general kinds refuse with the rank verdict (docs/algorithms.md §5.7).

Tolerances: pose error < 1e-6 relative; ray angle < 1e-6°, except the two spherical
mirror cameras (nearly central, docs/algorithms.md §4.5), whose simulated rays are themselves only
exact to ~3e-7° (ray tracing) and whose linear axial solution is ill-conditioned:
< 3e-6° there.
"""

import numpy as np
import pytest

from core.calib import (DegenerateConfiguration, axial_planar, central_planar,
                        fit_rays, noncentral_planar)
from core.sim.truth import pose_errors, ray_angle_deg, sim_dense

TYPES = ["pinhole", "fisheye", "parabolic", "hyperbolic", "spherical", "spherical-axial",
         "hyperbolic-offaxis", "stereo", "rig"]
NEARLY_CENTRAL = {"spherical", "spherical-axial"}


def solve(kind, table):
    ps = table.common([0, 1, 2])
    if kind == "central":
        return central_planar(list(table.Q))
    if kind == "axial":
        return axial_planar(*table.Q[[0, 1, 2]][:, ps])
    return noncentral_planar(*table.Q[[0, 1, 2]][:, ps])


@pytest.mark.parametrize("typ", TYPES)
def test_true_kind_exact(typ):
    n_side = 40 if typ in NEARLY_CENTRAL else 24
    tr, table, cam, kind = sim_dense(typ, K=3, seed=0, n_side=n_side)
    ps = table.common([0, 1, 2])
    assert len(ps) >= 15
    res = solve(kind, table)
    rot, trans = pose_errors(res.R, res.t, tr.R, tr.t)
    assert rot < 1e-6 and trans < 1e-6
    axis = None if res.axis_point is None else (res.axis_point, res.axis_dir)
    o, d, n = fit_rays(table, res.R, res.t, kind, center=res.center, axis=axis)
    tol = 3e-6 if typ in NEARLY_CENTRAL else 1e-6
    assert ray_angle_deg(d[ps], tr.d[ps]).max() < tol


@pytest.mark.parametrize("typ,solver,word", [
    ("pinhole", noncentral_planar, "central"),
    ("fisheye", axial_planar, "central"),
    ("stereo", noncentral_planar, "axial"),
    ("spherical-axial", noncentral_planar, "axial"),
])
def test_more_general_solver_refuses(typ, solver, word):
    tr, table, cam, kind = sim_dense(typ, K=3, seed=1)
    ps = table.common([0, 1, 2])
    with pytest.raises(DegenerateConfiguration, match=f"data look {word}"):
        solver(*table.Q[[0, 1, 2]][:, ps])


def test_pushbroom_two_axes_reported():
    """A linear pushbroom's rays meet two lines: the axial tensor is not unique (nullity 2)."""
    tr, table, cam, kind = sim_dense("pushbroom", K=3, seed=0)
    ps = table.common([0, 1, 2])
    with pytest.raises(DegenerateConfiguration, match="two lines"):
        axial_planar(*table.Q[[0, 1, 2]][:, ps])


def test_central_planar_mirror_side_on_simulator():
    """The simulator shows planar grids from their printed (+z) side: O_z > 0 must hold."""
    tr, table, cam, kind = sim_dense("pinhole", K=4, seed=2)
    res = central_planar(list(table.Q))
    assert res.center[2] > 0
    np.testing.assert_allclose(res.center, tr.center, atol=1e-8)
