"""Whether 4 translations suit the traced affine calibration, predicted from their FOEs
(core.selfcal.flow_advice), and an FOE refined from the curves traced near it
(core.selfcal.flow_traced.refine_foe)."""
import itertools

import numpy as np
import pytest

from core.selfcal.flow import StepFlow
from core.selfcal.flow_advice import NEAR_FOE_PX, cycle_advice, predicted_cycles
from core.selfcal.flow_curves import FlowCurve, MotionFlow
from core.selfcal.flow_traced import refine_foe


def _meet(a, b, c, d):
    x = np.cross(np.cross([*a, 1.0], [*b, 1.0]), np.cross([*c, 1.0], [*d, 1.0]))
    return x[:2] / x[2]


@pytest.mark.parametrize("seed", range(5))
def test_the_predicted_cycles_close_on_lines_through_the_foes(seed):
    """Under a pinhole the curves are the lines through the FOEs: every predicted P, Q, R
    closes the loop P → Q → R → P of its ordered pair (i, j), and P is the harmonic
    conjugate of F_i with respect to F_j and the diagonal point F_i F_j ∩ F_k F_l."""
    f = np.random.default_rng(seed).uniform(0, 300, (4, 2))
    tri = predicted_cycles(f)
    assert len(tri) == 4
    pts = tri.reshape(-1, 2)
    for i, j in itertools.permutations(range(4), 2):
        k, l = sorted(set(range(4)) - {i, j})
        d = _meet(f[i], f[j], f[k], f[l])
        u = (f[j] - f[i]) / np.linalg.norm(f[j] - f[i])
        a, b = (f[j] - f[i]) @ u, (d - f[i]) @ u
        h = f[i] + 2 * a * b / (a + b) * u                 # (F_j, D; F_i, H) = −1, F_i at 0
        q = _meet(h, f[k], f[i], f[l])
        r = _meet(q, f[j], f[i], f[k])
        np.testing.assert_allclose(_meet(r, f[l], f[i], f[j]), h, atol=1e-6 * np.abs(h).max())
        assert np.linalg.norm(pts - h, axis=1).min() < 1e-6 * np.abs(h).max()


def _tr(name, foe):
    return MotionFlow(name, "translation", (FlowCurve(np.array([[0.0, 0], [1, 1]]), name),), centre=foe)


def test_the_advice_says_what_to_change():
    spread = [(212, 118), (202, 199), (96, 103), (106, 39)]
    adv = cycle_advice([_tr(f"t{m}", f) for m, f in enumerate(spread)], (320, 240))
    assert adv.suits and adv.nearest_px >= NEAR_FOE_PX and "suit" in adv.message
    close = [(150, 110), (175, 112), (172, 135), (149, 133)]          # a quadrangle 25 px across
    adv = cycle_advice([_tr(f"t{m}", f) for m, f in enumerate(close)], (320, 240))
    assert not adv.suits and "within" in adv.message and "further apart" in adv.message
    assert "exactly 4" in cycle_advice([_tr("t", (1, 1))] * 3, (320, 240)).message


def _radial(foe, shape=(240, 320), c=0.2):
    """The exact flows of a pinhole translating towards a fronto-parallel plane: p ↦
    F + (1 + c)(p − F), and back."""
    v, u = np.mgrid[0:shape[0], 0:shape[1]].astype(np.float32)
    d = np.dstack([u - foe[0], v - foe[1]])
    return StepFlow(1, c * d, (1 / (1 + c) - 1) * d, np.ones(shape, bool))


def test_an_foe_is_refined_onto_the_meeting_point_of_its_curves():
    truth = np.array([161.3, 118.7])
    flow = _radial(truth)
    for start in ([163.0, 117.5], [159.8, 120.4]):
        assert np.linalg.norm(refine_foe([flow], np.array(start), "t") - truth) < 0.05


def test_a_refusal_of_the_tracer_says_what_to_change():
    """Four translations whose FOEs lie 10 px apart (a small quadrangle, as the thesis's
    25 px one at its scale): the cycle points fall within 5 px of an FOE, where the flow is
    shorter than the tracer follows (0.5 px at 8 px here), no cycle closes, and the
    refusal names the FOE and what to change."""
    from core.selfcal import SelfCalibrationError
    from core.selfcal.flow_traced import traced_affine

    foes = [(60.0, 45.0), (70.0, 45.8), (68.8, 55.0), (59.6, 54.2)]
    flows = [[_radial(f, (90, 120), c=0.06)] for f in foes]
    mfs = [MotionFlow(f"t{m}", "translation", (), centre=f) for m, f in enumerate(foes)]
    assert not cycle_advice([MotionFlow(m.name, m.kind, (), m.centre, tracing=fl[0])
                             for m, fl in zip(mfs, flows)], (120, 90)).suits
    with pytest.raises(SelfCalibrationError, match=r"no cycle .* closes \(12 of the 12 sides traced\): the predicted cycle points lie within "
                                                   r"\d+ px of the FOE of t\d.*further apart"):
        traced_affine(mfs, flows)
