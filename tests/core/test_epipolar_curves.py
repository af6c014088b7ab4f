"""Epipolar curves in pixels (docs/epipolar.md §2.4): distances to lines/circles/conics, epipoles,
line-pair splitting, and the clipped polylines a GUI draws for a clicked pixel."""
import numpy as np
import pytest

from core import epipolar as ep
from core.epipolar.curves import (curve_conic, distance_to_circles, distance_to_conics,
                                  intersect_conics, split_line_pair)
from core.epipolar.synthetic import pair_cameras, sample_scene

rng = np.random.default_rng(11)


def test_circle_distance_is_exact_and_stable_for_huge_radii():
    c, R = np.array([300.0, 200.0]), 150.0
    p = rng.uniform(0, 600, (50, 2))
    coeff = np.array([1.0, -2 * c[0], -2 * c[1], c @ c - R * R])
    d = distance_to_circles(p, np.tile(coeff, (50, 1)))
    assert np.allclose(d, np.abs(np.linalg.norm(p - c, axis=1) - R), atol=1e-9)
    # a circle of radius 1e9 px through (0, 0) tangent to the u axis is the line v = 0
    Rb = 1e9
    coeff = np.array([1.0, 0.0, -2 * Rb, 0.0])
    assert np.allclose(distance_to_circles(p, np.tile(coeff, (50, 1))), np.abs(p[:, 1]), atol=1e-3)


def test_conic_distance_matches_dense_sampling_for_an_ellipse():
    C = np.diag([1 / 200.0 ** 2, 1 / 80.0 ** 2, -1.0])
    w = ep.lift_conic(C)
    t = np.linspace(0, 2 * np.pi, 200001)  # spacing 0.005 px: brute force within 0.003 px
    curve = np.column_stack([200 * np.cos(t), 80 * np.sin(t)])
    p = curve[rng.integers(0, len(t), 12)] + rng.normal(0, 2.0, (12, 2))
    brute = np.array([np.min(np.linalg.norm(curve - q, axis=1)) for q in p])
    assert np.allclose(distance_to_conics(p, np.tile(w, (12, 1))), brute, atol=3e-3)


def test_line_pair_split_recovers_both_lines():
    l1, l2 = np.array([1.0, -2.0, 30.0]), np.array([0.3, 1.0, -200.0])
    C = np.outer(l1, l2) + np.outer(l2, l1)
    a, b = split_line_pair(C)
    got = sorted([a / np.linalg.norm(a) * np.sign(a[0]), b / np.linalg.norm(b) * np.sign(b[0])],
                 key=lambda v: v[1])
    want = sorted([l / np.linalg.norm(l) * np.sign(l[0]) for l in (l1, l2)], key=lambda v: v[1])
    assert np.allclose(got, want)
    with pytest.raises(ValueError):
        split_line_pair(np.diag([1.0, 1.0, 1.0]))


def test_conic_intersection():
    c1 = np.diag([1.0, 1.0, -100.0 ** 2])          # circle radius 100
    c2 = np.diag([1 / 150.0 ** 2, 1 / 50.0 ** 2, -1.0])  # ellipse
    pts = intersect_conics(c1, c2)
    assert len(pts) == 4
    h = np.column_stack([pts, np.ones(4)])
    assert np.allclose(np.einsum("ni,ij,nj->n", h, c1, h), 0, atol=1e-6)
    assert np.allclose(np.einsum("ni,ij,nj->n", h, c2, h) * 1e4, 0, atol=1e-5)


@pytest.mark.parametrize("k1,k2", [("persp", "para"), ("para", "para"), ("persp", "para6"),
                                   ("para6", "division6"), ("persp", "hyper")])
def test_epipoles_are_images_of_the_other_centre_and_lie_on_every_curve(k1, k2):
    c1, c2 = pair_cameras(k1, k2)
    _, (p1, p2) = sample_scene([c1, c2], 30, rng)
    fund = ep.fundamental_from_cameras(c1, c2, k1, k2)
    for img, cam, other, src in ((1, c1, c2, p2), (2, c2, c1, p1)):
        e = ep.epipoles(fund, img)
        # the image of the other centre is an epipole
        direct = cam.project(other.center[None])[0]
        if np.all(np.isfinite(direct)):
            assert np.min(np.linalg.norm(e - direct, axis=1)) < 1e-5 * (1 + np.linalg.norm(direct))
        for q in src[:10]:
            curve = ep.epipolar_curve(fund, q, source=3 - img)
            lifting = fund.spec.lift1 if img == 1 else fund.spec.lift2
            d = ep.distance_to_curves(e, np.tile(curve.coeffs, (len(e), 1)), lifting)
            assert np.all(d < 1e-5 * (1 + np.abs(e).max()))


def test_para_side_has_two_epipoles_and_perspective_one():
    c1, c2 = pair_cameras("persp", "para")
    fund = ep.fundamental_from_cameras(c1, c2)
    assert len(ep.epipoles(fund, 1)) == 1 and len(ep.epipoles(fund, 2)) == 2


@pytest.mark.parametrize("k1,k2,kind", [("persp", "para", "circle"), ("para", "persp", "line"),
                                        ("persp", "para6", "conic"), ("hyper", "persp", "line_pair"),
                                        ("persp", "persp", "line")])
def test_clicked_pixel_curve_polylines_pass_through_the_match_inside_the_image(k1, k2, kind):
    c1, c2 = pair_cameras(k1, k2)
    _, (p1, p2) = sample_scene([c1, c2], 5, rng)
    fund = ep.fundamental_from_cameras(c1, c2, k1, k2)
    w, h = c2.image_size
    for q1, q2 in zip(p1, p2):
        curve = ep.epipolar_curve(fund, q1, source=1, image_size=(w, h))
        assert curve.kind == kind
        assert curve.polylines
        P = np.vstack(curve.polylines)
        assert np.all((P[:, 0] >= -0.5 - 1e-6) & (P[:, 0] <= w - 0.5 + 1e-6))
        assert np.all((P[:, 1] >= -0.5 - 1e-6) & (P[:, 1] <= h - 0.5 + 1e-6))
        # the polyline samples lie on the curve, and the match is close to the polyline
        Hm = np.column_stack([P, np.ones(len(P))])
        vals = np.abs(np.einsum("ni,ij,nj->n", Hm, curve.conic, Hm))
        grad = np.linalg.norm(2 * (Hm @ curve.conic)[:, :2], axis=1)
        assert np.all(vals / np.maximum(grad, 1e-300) < 1e-6)
        segs = [np.linalg.norm(np.diff(pl, axis=0), axis=1).max() if len(pl) > 1 else 0
                for pl in curve.polylines]
        dmin = min(np.min(np.linalg.norm(pl - q2, axis=1)) for pl in curve.polylines)
        assert dmin <= max(segs) + 1e-6
    # reverse direction too
    curve = ep.epipolar_curve(fund, p2[0], source=2, image_size=c1.image_size)
    assert curve.polylines


def test_curve_conic_of_circle_vector():
    C = curve_conic(np.array([2.0, -4.0, 6.0, 1.0]), "sturm4")
    assert np.allclose(C, [[2, 0, -2], [0, 2, 3], [-2, 3, 1]])
