"""Parametric camera models: agreement with OpenCV, exact round trips, domains, JSON, errors."""
from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.models import (DivisionModel, FisheyeModel, ModelError, ParaCatadioptricModel,
                         PinholeModel, UnifiedModel, model_from_dict)
from core.models.division import sturm_lift
from core.models.fisheye import kb_theta_limit
from core.models.pinhole import brown_radius_limit

HYP = dict(max_examples=60, deadline=None, derandomize=True)


def random_directions(rng, n, theta_max=math.pi, area_uniform=True):
    """(n, 3) unit vectors on the sphere cap θ < theta_max around +z, uniform in area
    (or in θ, denser near the axis, when ``area_uniform`` is False)."""
    if area_uniform:
        cos_t = rng.uniform(math.cos(theta_max), 1.0, n)
    else:
        cos_t = np.cos(rng.uniform(0.0, theta_max, n))
    phi = rng.uniform(0, 2 * math.pi, n)
    sin_t = np.sqrt(1 - cos_t ** 2)
    return np.column_stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t])


def random_pixels(model, rng, n):
    w, h = model.image_size
    return rng.uniform([-0.5, -0.5], [w - 0.5, h - 0.5], (n, 2))


def angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1))


# --- model strategies (realistic parameter ranges) ------------------------------------------
@st.composite
def pinholes(draw):
    w, h = draw(st.sampled_from([(640, 480), (1280, 720), (1920, 1080)]))
    fx = draw(st.floats(0.4 * w, 1.5 * w))
    return PinholeModel(
        fx=fx, fy=fx * draw(st.floats(0.95, 1.05)),
        cx=w / 2 + draw(st.floats(-30, 30)), cy=h / 2 + draw(st.floats(-30, 30)),
        k1=draw(st.floats(-0.4, 0.4)), k2=draw(st.floats(-0.2, 0.2)),
        p1=draw(st.floats(-2e-3, 2e-3)), p2=draw(st.floats(-2e-3, 2e-3)),
        k3=draw(st.floats(-0.05, 0.05)), image_size=(w, h))


@st.composite
def fisheyes(draw):
    w, h = 1280, 960
    f = draw(st.floats(200, 500))
    return FisheyeModel(fx=f, fy=f * draw(st.floats(0.98, 1.02)),
                        cx=639.5 + draw(st.floats(-20, 20)), cy=479.5 + draw(st.floats(-20, 20)),
                        k1=draw(st.floats(-0.05, 0.1)), k2=draw(st.floats(-0.02, 0.02)),
                        k3=draw(st.floats(-5e-3, 5e-3)), k4=draw(st.floats(-1e-3, 1e-3)),
                        image_size=(w, h))


@st.composite
def unifieds(draw):
    w, h = 1024, 768
    f = draw(st.floats(250, 800))
    return UnifiedModel(xi=draw(st.floats(0.0, 1.6)), fx=f, fy=f * draw(st.floats(0.98, 1.02)),
                        cx=511.5 + draw(st.floats(-20, 20)), cy=383.5 + draw(st.floats(-20, 20)),
                        k1=draw(st.floats(-0.2, 0.2)), k2=draw(st.floats(-0.05, 0.05)),
                        p1=draw(st.floats(-1e-3, 1e-3)), p2=draw(st.floats(-1e-3, 1e-3)),
                        image_size=(w, h))


@st.composite
def divisions(draw):
    return DivisionModel(cx=639.5 + draw(st.floats(-20, 20)), cy=479.5 + draw(st.floats(-20, 20)),
                         f=draw(st.floats(200, 1000)), xi_d=draw(st.floats(-2e-6, 1e-6)),
                         image_size=(1280, 960))


@st.composite
def paras(draw):
    return ParaCatadioptricModel(r=draw(st.floats(100, 600)), x0=639.5 + draw(st.floats(-30, 30)),
                                 y0=479.5 + draw(st.floats(-30, 30)), image_size=(1280, 960))


STRATEGIES = {"pinhole": pinholes(), "fisheye": fisheyes(), "unified": unifieds(),
              "division": divisions(), "para": paras()}


# --- agreement with OpenCV --------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(5))
def test_pinhole_matches_cv2_projectPoints(seed):
    rng = np.random.default_rng(seed)
    m = PinholeModel(fx=rng.uniform(300, 1500), fy=rng.uniform(300, 1500),
                     cx=rng.uniform(300, 700), cy=rng.uniform(200, 500),
                     k1=rng.uniform(-0.4, 0.4), k2=rng.uniform(-0.2, 0.2),
                     p1=rng.uniform(-2e-3, 2e-3), p2=rng.uniform(-2e-3, 2e-3),
                     k3=rng.uniform(-0.05, 0.05), image_size=(1024, 768))
    P = rng.uniform([-1, -1, 0.5], [1, 1, 3], (2000, 3))
    ref = cv2.projectPoints(P, np.zeros(3), np.zeros(3), m.camera_matrix(), m.dist_coeffs())[0][:, 0]
    uv = m.project(P)
    ok = np.isfinite(uv[:, 0])
    r = np.hypot(P[:, 0] / P[:, 2], P[:, 1] / P[:, 2])
    assert ok[r < 0.9 * m.r_max].all()
    assert ok.sum() > 500
    assert np.abs(uv[ok] - ref[ok]).max() < 1e-6


@pytest.mark.parametrize("seed", range(5))
def test_fisheye_matches_cv2_fisheye_projectPoints(seed):
    rng = np.random.default_rng(seed)
    m = FisheyeModel(fx=rng.uniform(200, 600), fy=rng.uniform(200, 600),
                     cx=rng.uniform(500, 700), cy=rng.uniform(400, 500),
                     k1=rng.uniform(-0.05, 0.1), k2=rng.uniform(-0.02, 0.02),
                     k3=rng.uniform(-5e-3, 5e-3), k4=rng.uniform(-1e-3, 1e-3), image_size=(1280, 960))
    X = random_directions(rng, 2000, math.radians(89.5)) * rng.uniform(0.5, 10, (2000, 1))
    ref = cv2.fisheye.projectPoints(X[:, None, :], np.zeros(3), np.zeros(3),
                                    m.camera_matrix(), m.dist_coeffs())[0][:, 0]
    uv = m.project(X)
    assert np.isfinite(uv).all()
    assert np.abs(uv - ref).max() < 1e-6


@pytest.mark.parametrize("xi", [0.0, 0.3, 0.8, 1.0, 1.6])
def test_unified_matches_barreto_closed_form_through_cv2(xi):
    # cv2.omnidir (contrib) is not in opencv-python-headless; Barreto's form is independent:
    # the unified image of X is the OpenCV pinhole image of (X, Y, Z + ξ|X|).
    rng = np.random.default_rng(7)
    m = UnifiedModel(xi=xi, fx=420.0, fy=410.0, cx=515.0, cy=380.0, k1=-0.12, k2=0.03,
                     p1=4e-4, p2=-3e-4, image_size=(1024, 768))
    X = random_directions(rng, 3000) * rng.uniform(0.5, 5, (3000, 1))
    uv = m.project(X)
    ok = np.abs(uv[:, 0]) < 1e5                   # finite, and not at 1e17 px near the boundary
    Xh = X.copy()
    Xh[:, 2] += xi * np.linalg.norm(X, axis=1)
    inside = (X[:, 2] / np.linalg.norm(X, axis=1) > m.cos_min + 1e-6)
    Xh, ok_ref = Xh[ok], inside[ok]
    assert ok_ref.all()                        # projected points are in front of (0,0,-ξ)
    assert ok.sum() > 300
    ref = cv2.projectPoints(Xh, np.zeros(3), np.zeros(3), m.camera_matrix(),
                            np.r_[m.dist_coeffs(), 0.0])[0][:, 0]
    assert np.abs(uv[ok] - ref).max() < 1e-6


# --- hypothesis round trips over each valid domain ------------------------------------------
@pytest.mark.parametrize("name", list(STRATEGIES))
def test_project_unproject_round_trip(name):
    @settings(**HYP)
    @given(model=STRATEGIES[name], seed=st.integers(0, 2 ** 32 - 1))
    def check(model, seed):
        rng = np.random.default_rng(seed)
        q = random_pixels(model, rng, 300)
        o, d = model.unproject(q)
        ok = np.isfinite(d[:, 0])
        assert ok.sum() >= 10, f"too few valid pixels for {model}"
        assert np.abs(np.linalg.norm(d[ok], axis=1) - 1).max() < 1e-12
        assert np.all(o[ok] == 0) and np.isnan(o[~ok]).all()
        err = np.abs(model.project(d[ok] * rng.uniform(0.1, 100, (ok.sum(), 1))) - q[ok]).max()
        assert err < 1e-9

    check()


@pytest.mark.parametrize("name", list(STRATEGIES))
def test_unproject_project_direction_round_trip(name):
    @settings(**HYP)
    @given(model=STRATEGIES[name], seed=st.integers(0, 2 ** 32 - 1))
    def check(model, seed):
        rng = np.random.default_rng(seed)
        X = random_directions(rng, 1000, area_uniform=False) * rng.uniform(0.1, 100, (1000, 1))
        uv = model.project(X)
        keep = model.in_image(uv)
        assert keep.sum() > 10
        _, d = model.unproject(uv[keep])
        assert np.isfinite(d).all()
        assert angle(d, X[keep]).max() < 1e-9

    check()


# --- domains -----------------------------------------------------------------------------------
def test_pinhole_nan_behind_and_outside():
    m = PinholeModel(500.0, 500.0, 320.0, 240.0, k1=-0.1, image_size=(640, 480))
    uv = m.project(np.array([[0.1, 0.2, -1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0],
                             [0.1, 0.2, 1.0]]))
    assert np.isnan(uv[:4]).all() and np.isfinite(uv[4]).all()
    o, d = m.unproject(np.array([[-0.6, 10.0], [640.0, 10.0], [10.0, 479.6], [np.nan, 1.0], [0.0, 0.0]]))
    assert np.isnan(d[:4]).all() and np.isnan(o[:4]).all() and np.isfinite(d[4]).all()


def test_pinhole_radius_limit_bounds_the_domain():
    # k1 < 0 alone: r (1 + k1 r²) peaks at r = 1/sqrt(-3 k1).
    k1 = -0.2
    m = PinholeModel(300.0, 300.0, 319.5, 239.5, k1=k1, image_size=(640, 480))
    assert m.r_max == pytest.approx(1 / math.sqrt(-3 * k1), rel=1e-14)
    rd_max = m.r_max * (1 + k1 * m.r_max ** 2)            # largest distorted radius (≈ 0.86)
    rd = np.array([0.5, 0.99, 1.01, 1.05]) * rd_max
    q = np.column_stack([319.5 + 300 * rd * 0.6, 239.5 + 300 * rd * 0.8])
    assert m.in_image(q).all()
    _, d = m.unproject(q)
    assert np.isfinite(d[:2]).all() and np.isnan(d[2:]).all()
    r = np.array([0.5, 0.999, 1.001, 2.0]) * m.r_max
    uv = m.project(np.column_stack([r, np.zeros(4), np.ones(4)]))
    assert np.isfinite(uv[:2]).all() and np.isnan(uv[2:]).all()
    assert brown_radius_limit(0.1, 0.01, 0.0) == math.inf


def test_pinhole_undistortion_beats_opencv_fixed_iterations():
    m = PinholeModel(400.0, 400.0, 319.5, 239.5, k1=-0.35, k2=0.12, p1=2e-3, p2=-1e-3, k3=-0.015,
                     image_size=(640, 480))
    rng = np.random.default_rng(3)
    q = random_pixels(m, rng, 2000)
    _, d = m.unproject(q)
    ok = np.isfinite(d[:, 0])
    assert ok.all()
    ours = np.abs(m.project(d) - q).max()
    cvx = cv2.undistortPoints(q[:, None], m.camera_matrix(), m.dist_coeffs())[:, 0]
    theirs = np.abs(m.project(np.column_stack([cvx, np.ones(len(q))])) - q).max()
    assert ours < 1e-9 < 1e-3 < theirs


def test_fisheye_beyond_180_degrees():
    # k1 < 0 keeps r(θ) increasing up to θ ≈ 2.58 rad (148°) with k1 = -0.05
    m = FisheyeModel(fx=250.0, fy=250.0, cx=639.5, cy=479.5, k1=-0.05, image_size=(1280, 960))
    assert m.theta_limit == pytest.approx(1 / math.sqrt(0.15), rel=1e-12)
    th = np.radians([60.0, 90.0, 100.0, 140.0])
    X = np.column_stack([np.sin(th) * 0.6, np.sin(th) * 0.8, np.cos(th)]) * 3.0
    uv = m.project(X)
    assert np.isfinite(uv).all() and m.in_image(uv).all()
    rad = np.hypot(uv[:, 0] - 639.5, uv[:, 1] - 479.5)
    assert np.all(np.diff(rad) > 0)
    assert rad[2] == pytest.approx(250 * th[2] * (1 - 0.05 * th[2] ** 2), rel=1e-13)
    _, d = m.unproject(uv)
    np.testing.assert_allclose(np.arccos(d[:, 2]), th, atol=1e-12)
    assert d[2, 2] < 0                                    # θ = 100° is behind the camera
    np.testing.assert_allclose(d, X / 3.0, atol=1e-12)
    # beyond theta_max: not imaged; with an explicit smaller theta_max the domain shrinks
    assert np.isnan(m.project(np.array([[0.1, 0.0, -1.0]]))).all()
    m100 = FisheyeModel(250.0, 250.0, 639.5, 479.5, k1=-0.05, image_size=(1280, 960),
                        theta_max=math.radians(95))
    assert np.isnan(m100.project(X[2:])).all() and np.isfinite(m100.project(X[:2])).all()
    assert np.isnan(m100.unproject(uv[2:])[1]).all()
    # a theta_max beyond the monotonic limit is clipped to it
    assert FisheyeModel(250.0, 250.0, 639.5, 479.5, k1=-0.05, image_size=(1280, 960),
                        theta_max=3.0).theta_limit == m.theta_limit


def test_fisheye_default_theta_max_capped_at_pi():
    assert kb_theta_limit(0.0, 0.0, 0.0, 0.0) == math.pi
    m = FisheyeModel(150.0, 150.0, 639.5, 479.5, image_size=(1280, 960))
    th = np.radians([170.0, 179.9])
    uv = m.project(np.column_stack([np.sin(th), np.zeros(2), np.cos(th)]))
    assert np.isfinite(uv).all()
    assert np.isnan(m.project(np.array([[0.0, 0.0, -1.0]]))).all()


def test_unified_special_cases():
    rng = np.random.default_rng(11)
    X = random_directions(rng, 500, math.radians(60))
    u0 = UnifiedModel(0.0, 500.0, 510.0, 320.0, 240.0, k1=-0.1, k2=0.02, p1=1e-3, p2=2e-4,
                      image_size=(640, 480))
    ph = PinholeModel(500.0, 510.0, 320.0, 240.0, k1=-0.1, k2=0.02, p1=1e-3, p2=2e-4,
                      image_size=(640, 480))
    np.testing.assert_allclose(u0.project(X), ph.project(X), atol=1e-9)
    assert np.isnan(u0.project(np.array([[1.0, 0.0, -0.01]]))).all()
    # ξ = 1 is the para-catadioptric camera with r = f
    u1 = UnifiedModel(1.0, 300.0, 300.0, 639.5, 479.5, image_size=(1280, 960))
    pc = ParaCatadioptricModel(300.0, 639.5, 479.5, (1280, 960))
    Y = random_directions(rng, 500, math.radians(170))
    np.testing.assert_allclose(u1.project(Y), pc.project(Y), atol=1e-9)
    # ξ > 1: the sphere map folds at cos θ = -1/ξ, image radius 1/sqrt(ξ²-1) (normalised)
    u2 = UnifiedModel(1.5, 100.0, 100.0, 511.5, 383.5, image_size=(1024, 768))
    c = -1 / 1.5
    th = np.arccos([c + 1e-3, c - 1e-3])
    uv = u2.project(np.column_stack([np.sin(th), np.zeros(2), np.cos(th)]))
    assert np.isfinite(uv[0]).all() and np.isnan(uv[1]).all()
    assert (uv[0, 0] - 511.5) / 100 == pytest.approx(1 / math.sqrt(1.25), rel=1e-2)
    _, d = u2.unproject(np.array([[511.5 + 100 / math.sqrt(1.25) + 1.0, 383.5]]))
    assert np.isnan(d).all()


# --- para-catadioptric and division: liftings, frames, equivalence ----------------------------
def test_para_matches_mirror_simulation_and_sturm_frame():
    # Sturm's physical model (docs/epipolar.md §1.3): mirror Z = m(X²+Y²) − 1/(4m), focus at the
    # origin, orthographic camera (u, v) = ((kX + t1)/d, (kY + t2)/d). The viewpoint → mirror-point
    # ray in Sturm's frame is the mirror point itself; our frame flips Z.
    mm, k, dd, t1, t2 = 0.8, 350.0, 1.3, 820.0, 610.0
    cam = ParaCatadioptricModel(r=k / (2 * mm * dd), x0=t1 / dd, y0=t2 / dd, image_size=(1280, 960))
    rng = np.random.default_rng(5)
    q = random_pixels(cam, rng, 500)
    X = (q[:, 0] * dd - t1) / k
    Y = (q[:, 1] * dd - t2) / k
    M = np.column_stack([X, Y, mm * (X ** 2 + Y ** 2) - 1 / (4 * mm)])
    ray_sturm = M / np.linalg.norm(M, axis=1, keepdims=True)
    _, d = cam.unproject(q)
    np.testing.assert_allclose(d, ray_sturm * [1, 1, -1], atol=1e-12)
    # the horizon (Z = 0) images on the circle of radius r around (x0, y0)
    phi = rng.uniform(0, 2 * np.pi, 50)
    uv = cam.project(np.column_stack([np.cos(phi), np.sin(phi), np.zeros(50)]))
    np.testing.assert_allclose(np.hypot(uv[:, 0] - cam.x0, uv[:, 1] - cam.y0), cam.r, rtol=1e-13)
    # sees beyond 180°: everything except -z
    Y3 = random_directions(rng, 1000, math.radians(179.9))
    assert np.isfinite(cam.project(Y3)).all()
    assert np.isnan(cam.project(np.array([[0.0, 0.0, -2.0], [0.0, 0.0, 0.0]]))).all()


@pytest.mark.parametrize("cls_args", [
    (ParaCatadioptricModel, dict(r=280.0, x0=650.0, y0=470.0)),
    (DivisionModel, dict(cx=650.0, cy=470.0, f=480.0, xi_d=-1.5e-6)),
    (DivisionModel, dict(cx=630.0, cy=490.0, f=700.0, xi_d=4e-7)),
])
def test_lift_matrix_back_projects_sturm_lift(cls_args):
    cls, args = cls_args
    m = cls(**args, image_size=(1280, 960))
    rng = np.random.default_rng(2)
    q = random_pixels(m, rng, 400)
    _, d = m.unproject(q)
    ok = np.isfinite(d[:, 0])
    assert ok.sum() > 300
    B = m.lift_matrix()
    assert B.shape == (3, 4)
    ray = (B @ sturm_lift(q).T).T
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    np.testing.assert_allclose(ray[ok], d[ok], atol=1e-12)        # parallel with positive sign
    # docs/epipolar.md §1.3 eq. 10 (para) / §1.6 (division): the right null vector
    if cls is ParaCatadioptricModel:
        n = np.array([m.r ** 2 + m.x0 ** 2 + m.y0 ** 2, m.x0, m.y0, 1.0])
    else:
        n = np.array([m.cx ** 2 + m.cy ** 2 - 1 / m.xi_d, m.cx, m.cy, 1.0])
    assert np.abs(B @ n).max() < 1e-9 * np.abs(B).max() * np.abs(n).max()


def test_para_equals_division_model():
    pc = ParaCatadioptricModel(r=320.0, x0=642.0, y0=477.0, image_size=(1280, 960))
    dm = pc.as_division()
    assert dm.f == 160.0 and dm.xi_d == -1 / 320.0 ** 2
    rng = np.random.default_rng(9)
    q = random_pixels(pc, rng, 1000)
    np.testing.assert_allclose(dm.unproject(q)[1], pc.unproject(q)[1], atol=1e-12)
    X = random_directions(rng, 1000, math.radians(175))
    np.testing.assert_allclose(dm.project(X), pc.project(X), atol=1e-8)


def test_division_forward_map_is_the_spec_formula():
    m = DivisionModel(cx=600.0, cy=500.0, f=450.0, xi_d=-8e-7, image_size=(1280, 960))
    rng = np.random.default_rng(4)
    X = random_directions(rng, 300, math.radians(80))
    # docs/epipolar.md §1.5: ð(x) ~ (x, y, (z + sqrt(z² − 4ξ(x²+y²)))/2) applied to K x,
    # K = diag(f, f, 1)
    x, y, z = m.f * X[:, 0], m.f * X[:, 1], X[:, 2]
    w = (z + np.sqrt(z ** 2 - 4 * m.xi_d * (x ** 2 + y ** 2))) / 2
    np.testing.assert_allclose(m.project(X), np.column_stack([x / w + 600.0, y / w + 500.0]),
                               atol=1e-9)
    # distorted → undistorted is d / (1 + ξ|d|²), a pinhole image of focal f
    q = random_pixels(m, rng, 300)
    dd = q - [600.0, 500.0]
    und = dd / (1 + m.xi_d * np.sum(dd ** 2, axis=1, keepdims=True))
    _, d = m.unproject(q)
    np.testing.assert_allclose(d[:, :2] / d[:, 2:] * m.f, und, rtol=1e-11)
    # pincushion: defined only for ξ|d|² < 1
    mp = DivisionModel(cx=600.0, cy=500.0, f=450.0, xi_d=1e-5, image_size=(1280, 960))
    _, d = mp.unproject(np.array([[600.0 + 300.0, 500.0], [600.0 + 320.0, 500.0]]))
    assert np.isfinite(d[0]).all() and np.isnan(d[1]).all()


# --- parameters, JSON, validation --------------------------------------------------------------
ALL_MODELS = [
    PinholeModel(812.3456789012345, 809.1, 640.25, 359.75, k1=-0.2345678901234567, k2=0.0812,
                 p1=1.2345e-4, p2=-6.5e-5, k3=-0.0101, image_size=(1280, 720)),
    FisheyeModel(301.1, 300.9, 639.5, 479.5, 0.0211, -0.00532, 0.0011, -0.00012,
                 image_size=(1280, 960)),
    FisheyeModel(301.1, 300.9, 639.5, 479.5, 0.0211, image_size=(1280, 960), theta_max=1.9),
    UnifiedModel(0.8765432109876543, 402.5, 401.5, 511.5, 383.5, -0.05, 0.01, 1e-3, -1e-3,
                 image_size=(1024, 768)),
    DivisionModel(639.5, 479.5, 512.0, -4.123456789e-7, (1280, 960)),
    ParaCatadioptricModel(299.99999999999994, 639.5, 479.5, (1280, 960)),
]


@pytest.mark.parametrize("model", ALL_MODELS, ids=lambda m: m.name)
def test_json_round_trip_exact(model):
    d = model.to_dict()
    assert d["model"] == model.name and d["image_size"] == list(model.image_size)
    assert all(type(v) in (float, type(None)) for k, v in d.items() if k not in ("model", "image_size"))
    back = model_from_dict(json.loads(json.dumps(d)))
    assert back == model and type(back) is type(model)
    assert np.array_equal(back.params(), model.params())


@pytest.mark.parametrize("model", ALL_MODELS, ids=lambda m: m.name)
def test_with_params(model):
    p = model.params()
    assert p.shape == (len(model.param_names),)
    assert model.with_params(p) == model
    p2 = p.copy()
    p2[0] *= 1.01
    m2 = model.with_params(p2)
    assert m2 != model and getattr(m2, model.param_names[0]) == p2[0]
    assert m2.image_size == model.image_size
    with pytest.raises(ModelError):
        model.with_params(p[:-1])
    bad = p.copy()
    bad[0] = np.nan
    with pytest.raises(ModelError):
        model.with_params(bad)


SIZE = dict(image_size=(640, 480))


@pytest.mark.parametrize("cls,kwargs,match", [
    (PinholeModel, dict(fx=0.0, fy=500.0, cx=320.0, cy=240.0, **SIZE), "positive"),
    (PinholeModel, dict(fx=500.0, fy=-1.0, cx=320.0, cy=240.0, **SIZE), "positive"),
    (PinholeModel, dict(fx=math.nan, fy=500.0, cx=320.0, cy=240.0, **SIZE), "fx"),
    (PinholeModel, dict(fx=500.0, fy=500.0, cx=math.inf, cy=240.0, **SIZE), "cx"),
    (PinholeModel, dict(fx=500.0, fy=500.0, cx=320.0, cy=240.0, k1="0.1", **SIZE), "k1"),
    (PinholeModel, dict(fx=True, fy=500.0, cx=320.0, cy=240.0, **SIZE), "fx"),
    (PinholeModel, dict(fx=500.0, fy=500.0, cx=320.0, cy=240.0, image_size=(0, 480)), "image_size"),
    (PinholeModel, dict(fx=500.0, fy=500.0, cx=320.0, cy=240.0, image_size=(640.5, 480)), "image_size"),
    (PinholeModel, dict(fx=500.0, fy=500.0, cx=320.0, cy=240.0, image_size=(640,)), "image_size"),
    (PinholeModel, dict(fx=500.0, fy=500.0, cx=320.0, cy=240.0), "image_size"),
    (FisheyeModel, dict(fx=-300.0, fy=300.0, cx=320.0, cy=240.0, **SIZE), "positive"),
    (FisheyeModel, dict(fx=300.0, fy=300.0, cx=320.0, cy=240.0, theta_max=0.0, **SIZE), "theta_max"),
    (FisheyeModel, dict(fx=300.0, fy=300.0, cx=320.0, cy=240.0, theta_max=3.2, **SIZE), "theta_max"),
    (FisheyeModel, dict(fx=300.0, fy=300.0, cx=320.0, cy=240.0, k4=math.nan, **SIZE), "k4"),
    (UnifiedModel, dict(xi=-0.1, fx=300.0, fy=300.0, cx=320.0, cy=240.0, **SIZE), "xi"),
    (UnifiedModel, dict(xi=2.0, fx=300.0, fy=300.0, cx=320.0, cy=240.0, **SIZE), "xi"),
    (UnifiedModel, dict(xi=math.nan, fx=300.0, fy=300.0, cx=320.0, cy=240.0, **SIZE), "xi"),
    (UnifiedModel, dict(xi=0.5, fx=300.0, fy=0.0, cx=320.0, cy=240.0, **SIZE), "positive"),
    (DivisionModel, dict(cx=320.0, cy=240.0, f=0.0, xi_d=-1e-6, **SIZE), "positive"),
    (DivisionModel, dict(cx=320.0, cy=240.0, f=400.0, xi_d=math.inf, **SIZE), "xi_d"),
    (DivisionModel, dict(cx=None, cy=240.0, f=400.0, xi_d=0.0, **SIZE), "cx"),
    (ParaCatadioptricModel, dict(r=0.0, x0=320.0, y0=240.0, **SIZE), "positive"),
    (ParaCatadioptricModel, dict(r=-5.0, x0=320.0, y0=240.0, **SIZE), "positive"),
    (ParaCatadioptricModel, dict(r=200.0, x0=math.nan, y0=240.0, **SIZE), "x0"),
])
def test_invalid_parameters_rejected(cls, kwargs, match):
    with pytest.raises(ModelError, match=match) as info:
        cls(**kwargs)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("mutate,match", [
    (lambda d: d.update(model="fisheye"), "expected model"),
    (lambda d: d.pop("fx"), "missing"),
    (lambda d: d.update(focal=1.0), "unknown"),
    (lambda d: d.update(image_size=[640, "480"]), "image_size"),
    (lambda d: d.update(k1=None), "k1"),
])
def test_from_dict_rejects_malformed(mutate, match):
    d = ALL_MODELS[0].to_dict()
    mutate(d)
    with pytest.raises(ModelError, match=match):
        PinholeModel.from_dict(d)


def test_opencv_interop_round_trip():
    m = ALL_MODELS[0]
    K, dist = m.camera_matrix(), m.dist_coeffs()
    assert K.shape == (3, 3) and dist.shape == (5,)
    assert PinholeModel.from_opencv(K, dist, m.image_size) == m
    assert PinholeModel.from_opencv(K, np.r_[dist[:4]], m.image_size).k3 == 0.0
    assert PinholeModel.from_opencv(K, np.r_[dist, 0.0, 0.0, 0.0], m.image_size) == m
    with pytest.raises(ModelError, match="coefficients"):
        PinholeModel.from_opencv(K, np.r_[dist, 0.1, 0.0, 0.0], m.image_size)
    Ks = K.copy()
    Ks[0, 1] = 0.5
    with pytest.raises(ModelError, match="skew"):
        PinholeModel.from_opencv(Ks, dist, m.image_size)


@pytest.mark.parametrize("model", ALL_MODELS, ids=lambda m: m.name)
def test_degenerate_inputs(model):
    bad = np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 1.0], [np.inf, 0.0, 1.0], [0.0, 0.0, -1.0]])
    assert np.isnan(model.project(bad)).all()
    # projection depends on the direction only, without overflow for huge coordinates
    X = np.array([[0.3, -0.2, 1.0], [0.5, 0.4, 0.6]])
    np.testing.assert_allclose(model.project(X * 1e300), model.project(X), rtol=1e-13)
    np.testing.assert_allclose(model.project(X * 1e-300), model.project(X), rtol=1e-13)
    assert model.project(np.zeros((0, 3))).shape == (0, 2)
    o, d = model.unproject(np.zeros((0, 2)))
    assert o.shape == d.shape == (0, 3)
    assert model.project(X[0]).shape == (1, 2)
    with pytest.raises(ValueError):
        model.project(np.zeros((4, 2)))
