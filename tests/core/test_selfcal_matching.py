"""Dense (DIS) and feature (SIFT) matches on simulated textured scenes, against the
simulator's ground truth; forward–backward checking; bad input."""
import numpy as np
import pytest

from core.errors import RaycalError
from core.selfcal.errors import SelfCalibrationError
from core.selfcal.matching import Matches, dis_matches, fb_matches, flow_at, sift_matches, valid_area
from core.sim import make_camera
from core.sim.textured import Motion, TexturedScene, render_sequence, true_matches

SIZE = (320, 240)
SCENE = TexturedScene(seed=7)


@pytest.fixture(scope="module", params=["pinhole", "fisheye", "hyperbolic"])
def pair(request):
    cam = make_camera(request.param, SIZE, seed=3)
    seq = render_sequence(cam, SCENE, Motion("general", axis=(0.3, 1, 0.2), angle=np.radians(3),
                                             direction=(1, 0.2, 0.4), step=0.15), 2)
    return cam, seq


def _errors(cam, seq, m):
    truth = true_matches(cam, SCENE, seq.poses[0], seq.poses[1], m.src)
    return np.linalg.norm(m.dst - truth, axis=1)


def test_dis_matches_are_sub_pixel_and_confidence_ranks_them(pair):
    cam, seq = pair
    m = dis_matches(*seq.images, step=5.0)
    assert len(m) > 800 and np.all((m.confidence > 0) & (m.confidence <= 1))
    e = _errors(cam, seq, m)
    ok = np.isfinite(e)
    assert ok.mean() > 0.97
    e, c = e[ok], m.confidence[ok]
    assert np.median(e) < 0.15 and np.percentile(e, 95) < 0.6
    hi = c >= np.median(c)
    assert np.median(e[hi]) <= np.median(e[~hi])


def test_sift_matches_are_accurate_mutual_and_ratio_tested(pair):
    cam, seq = pair
    m = sift_matches(*seq.images)
    assert len(m) > 40
    e = _errors(cam, seq, m)
    assert np.mean(e[np.isfinite(e)] < 1.0) > 0.9
    assert np.all((m.confidence > 0.25 - 1e-9) & (m.confidence <= 1))      # ratio < 0.75
    strict = sift_matches(*seq.images, ratio=0.5)
    assert len(strict) < len(m) and strict.confidence.min() >= 0.5 - 1e-9


def test_the_forward_backward_check_drops_inconsistent_flow():
    a = np.full((60, 80), 100, np.uint8)
    f_ab = np.zeros((60, 80, 2), np.float32)
    f_ab[..., 0] = 2.0
    f_ba = -f_ab.copy()
    f_ba[20:40, 30:50] = (5.0, 3.0)            # the backward flow disagrees here
    u, v = np.meshgrid(np.arange(2.0, 70.0, 2.0), np.arange(2.0, 58.0, 2.0))
    p = np.column_stack([u.ravel(), v.ravel()])
    m = fb_matches(a, f_ab, f_ba, p, fb_tol=0.5)
    q = p + (2.0, 0.0)
    bad = (q[:, 0] > 29) & (q[:, 0] < 50) & (q[:, 1] > 19) & (q[:, 1] < 40)
    assert len(m) == np.count_nonzero(~bad)
    assert np.allclose(m.dst - m.src, (2.0, 0.0)) and np.allclose(m.confidence, 1.0)


def test_flow_at_is_bilinear_and_nan_outside():
    f = np.zeros((10, 12, 2), np.float32)
    f[..., 0] = np.arange(12)[None, :]
    f[..., 1] = np.arange(10)[:, None]
    s = flow_at(f, np.array([[3.25, 4.5], [-3.0, 2.0], [np.nan, 1.0]]))
    assert np.allclose(s[0], (3.25, 4.5), atol=1e-3) and np.isnan(s[1:]).all()


def test_valid_area_excludes_dark_and_flat_pixels():
    rng = np.random.default_rng(0)
    img = rng.integers(40, 200, (50, 60)).astype(np.uint8)
    img[:, :20] = 0
    img[:, 40:] = 120
    m = valid_area(img, margin=2)
    assert m[:, 25:35].all() and not m[:, :22].any() and not m[:, 46:].any()


def test_bad_input_is_refused_with_one_line_reasons():
    rng = np.random.default_rng(1)
    tex = rng.integers(0, 255, (64, 64)).astype(np.uint8)
    flat = np.full((64, 64), 128, np.uint8)
    cases = [lambda: dis_matches(tex, tex[:, :60]), lambda: dis_matches(flat, flat),
             lambda: sift_matches(flat, flat), lambda: dis_matches(tex, tex, step=0.1),
             lambda: dis_matches(tex, tex, fb_tol=-1), lambda: sift_matches(tex, tex, ratio=1.5),
             lambda: dis_matches(np.zeros((5, 5), np.uint8), np.zeros((5, 5), np.uint8)),
             lambda: Matches(np.zeros((3, 2)), np.zeros((2, 2)), np.zeros(3))]
    for case in cases:
        with pytest.raises(SelfCalibrationError) as err:
            case()
        assert isinstance(err.value, RaycalError) and "\n" not in str(err.value)
