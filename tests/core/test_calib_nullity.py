"""E11: rank behaviour of the linear systems on each class of data (docs/algorithms.md §5.7,
§10.1).

Reference values: docs/algorithms.md §5.7 (joint 23-column planar non-central system: 1 / 3 / 8
for non-central / axial / central data; single T1: 1 / 2 / 5) and thesis Table A.1 entries
reproduced for docs/algorithms.md §10.1 (NC-3D single tensor 21 / 18 / 17 on C / A / NC planar
data and 5 on central 3D data; C-3D single tensor 7 on C-planar, 6 on A- and NC-planar).
"""

import numpy as np
import pytest

from core.calib import nullity_report
from core.calib.degeneracy import NULLITY_TOL
from core.calib.nullity import spectrum
from core.calib.pixels import PixelTable
from core.sim.truth import make_truth

CASES = [
    ("noncentral_planar", True, {"noncentral": 1, "rig": 1, "stereo": 3, "axial": 3, "central": 8}),
    ("noncentral_planar_T1", True, {"noncentral": 1, "rig": 1, "axial": 2, "central": 5}),
    ("noncentral_3d_V", False, {"noncentral": 1, "axial": 2, "central": 5}),
    ("noncentral_3d_V", True, {"noncentral": 17, "axial": 18, "central": 21}),
    ("central_3d_V", True, {"noncentral": 6, "axial": 6, "central": 7}),
    ("central_3d", False, {"central": 1}),
    ("axial_planar_F", True, {"axial": 1, "stereo": 1, "central": 3, "rig": 0}),
]


@pytest.mark.parametrize("system,planar,expected", CASES)
def test_reference_nullities(system, planar, expected):
    for camera, nullity in expected.items():
        tr = make_truth(camera, K=3, n=250, planar=planar, seed=11)
        ng = 2 if system.startswith(("central_3d", "axial")) else 3
        s = spectrum(system, list(tr.Q[:ng]))
        assert int(np.sum(s <= NULLITY_TOL)) == nullity, (system, camera)


@pytest.mark.parametrize("camera,verdict", [("rig", "looks non-central"),
                                            ("stereo", "looks axial"),
                                            ("central", "looks central")])
def test_verdict_for_the_gui(camera, verdict):
    tr = make_truth(camera, K=3, n=200, seed=12)
    table = PixelTable(np.zeros((200, 2)), tr.Q, np.zeros((3, 200), bool),
                       np.array(["a", "b", "c"]))
    rep = nullity_report(table, [0, 1, 2], "noncentral_planar")
    assert rep.verdict == verdict
    assert rep.n_pixels == 200 and rep.singular_values[0] == 1.0


def test_verdict_survives_small_noise():
    """With noise the zeros become small: the largest trailing gap still tells the class."""
    tr = make_truth("central", K=3, n=300, seed=13)
    Q = tr.Q + np.concatenate([np.random.default_rng(0).normal(0, 1e-6, tr.Q.shape[:2] + (2,)),
                               np.zeros(tr.Q.shape[:2] + (1,))], -1)
    table = PixelTable(np.zeros((300, 2)), Q, np.zeros((3, 300), bool), np.array(["a", "b", "c"]))
    rep = nullity_report(table, [0, 1, 2], "noncentral_planar")
    assert rep.nullity == 0 and rep.gap_nullity == 8 and rep.verdict == "looks central"
