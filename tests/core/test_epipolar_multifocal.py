"""Trifocal (3-2-2) and quadrifocal (2-2-2-2) relations of mixed central views ([S] §3.4)."""
import dataclasses

import numpy as np
import pytest

from core import epipolar as ep
from core.epipolar.synthetic import demo_cameras, rotation, sample_scene

C = demo_cameras()
PARA, PERSP = C["para"], C["persp"]
PERSP2 = dataclasses.replace(PERSP, center=PERSP.center + np.array([0.3, 0.5, -0.2]),
                             R=rotation(0.1, 0.0, 0.05) @ PERSP.R)
PARA2 = dataclasses.replace(PARA, center=np.array([0.5, 0.4, -0.3]), R=rotation(0.3, 0.1, -0.2))
PARA3 = dataclasses.replace(PARA, center=np.array([-0.4, 0.6, 0.2]), R=rotation(-0.2, 0.2, 0.1))

TRIPLES = {  # name -> cameras; the tensor shape follows the views' liftings
    "4x3x3": [PARA, PERSP, PERSP2], "3x4x4": [PERSP, PARA, PARA2], "4x4x4": [PARA, PARA2, PARA3],
    "3x3x3": [PERSP, PERSP2, dataclasses.replace(PERSP2, center=PERSP2.center + [0.4, 0, 0])],
}
QUADS = {"4x4x4x4": [PARA, PARA2, PARA3, dataclasses.replace(PARA3, center=[0.2, -0.5, 0.4])],
         "4x3x3x3": [PARA, PERSP, PERSP2, dataclasses.replace(PERSP2, center=PERSP2.center + [0.4, 0, 0])]}


def residuals(T, cams, pixels):
    return ep.tensor_residuals(T, pixels, [c.default_lifting for c in cams])


@pytest.mark.parametrize("name", TRIPLES)
def test_trifocal_tensor_vanishes_on_triplets_only(name):
    cams = TRIPLES[name]
    T = ep.multifocal_tensor(cams, rows=((0, 1, 2), (0, 1), (1, 2)))
    assert "x".join(map(str, T.shape)) == name
    _, px = sample_scene(cams, 30, np.random.default_rng(0), ref=next(
        (i for i, c in enumerate(cams) if c.kind == "persp"), 0))
    assert residuals(T, cams, px).max() < 1e-10
    # a wrong third point breaks it
    wrong = [px[0], px[1], px[2][::-1]]
    assert np.median(residuals(T, cams, wrong)) > 1e-4


@pytest.mark.parametrize("name", QUADS)
def test_quadrifocal_tensor_vanishes_on_quadruplets(name):
    cams = QUADS[name]
    T = ep.multifocal_tensor(cams, rows=((0, 1), (1, 2), (0, 2), (0, 1)))
    assert "x".join(map(str, T.shape)) == name
    _, px = sample_scene(cams, 20, np.random.default_rng(1), ref=next(
        (i for i, c in enumerate(cams) if c.kind == "persp"), 0))
    assert residuals(T, cams, px).max() < 1e-10
    wrong = [px[0], px[1], px[2], px[3][::-1]]
    assert np.median(residuals(T, cams, wrong)) > 1e-4


def test_contraction_equals_the_joint_matrix_minor():
    cams = TRIPLES["4x3x3"]
    rows = ((0, 1, 2), (0, 1), (1, 2))
    T = ep.multifocal_tensor(cams, rows=rows)
    ls = [np.random.default_rng(2).normal(size=(1, T.shape[i])) for i in range(3)]
    M = ep.joint_matrix(cams, [l[0] for l in ls])
    sel = np.concatenate([3 * i + np.array(r) for i, r in enumerate(rows)])
    assert np.isclose(ep.contract(T, ls)[0], np.linalg.det(M[sel]))


def test_bifocal_joint_matrix_is_rank_deficient_and_its_det_is_the_epipolar_form():
    _, (a, b) = sample_scene([PERSP, PARA], 5, np.random.default_rng(3))
    la, lb = ep.lift(a, "plain"), ep.lift(b, "sturm4")
    F = ep.fundamental_from_cameras(PERSP, PARA).F
    for i in range(5):
        M = ep.joint_matrix([PERSP, PARA], [la[i], lb[i]])
        assert M.shape == (6, 6)
        assert abs(np.linalg.det(M)) < 1e-10 * np.prod(np.linalg.norm(M, axis=0))
    # for arbitrary lifted vectors det M is the bilinear form, up to one constant
    rng = np.random.default_rng(4)
    ratios = []
    for _ in range(3):
        x, y = rng.normal(size=3), rng.normal(size=4)
        ratios.append(np.linalg.det(ep.joint_matrix([PERSP, PARA], [x, y])) / (x @ F @ y))
    assert np.allclose(ratios, ratios[0])


def test_row_choices_that_vanish_identically_and_affine_views_are_refused():
    with pytest.raises(ValueError, match="unconstrained"):
        ep.multifocal_tensor(QUADS["4x4x4x4"], rows=((0, 1),) * 4)
    with pytest.raises(ValueError, match="totalling 7"):
        ep.multifocal_tensor(TRIPLES["4x3x3"], rows=((0, 1), (0, 1), (0, 1)))
    with pytest.raises(ep.EpipolarError, match="affine"):
        ep.multifocal_tensor([C["affine"], PERSP, PARA], rows=((0, 1, 2), (0, 1), (0, 1)))
