"""Flow curves from rendered image sequences, against the simulator's ground truth:
hop chains, closed curves and Θ, centre pixels, curve fits; bad input."""
import numpy as np
import pytest

from core.errors import RaycalError
from core.geometry import rotation_about
from core.jobs import Cancelled
from core.selfcal.errors import SelfCalibrationError
from core.selfcal.flow import hop_chains, motion_flow, step_flows, theta_from_hop_counts
from core.selfcal.flow_centre import flow_fixed_point, rotation_centre
from core.selfcal.flow_curves import CurveFit, FlowCurve, MotionFlow
from core.sim import make_camera
from core.sim.textured import Motion, TexturedScene, render_sequence

SIZE = (320, 240)
SCENE = TexturedScene(seed=5)
AXIS = np.array([0.06, -0.08, 1.0])
ANGLE = 2 * np.pi / 57.3          # a fractional hop count once around
HOP_TOL = 0.4                     # px: 95 % of single hops
CENTRE_TOL = 0.5                  # px
THETA_TOL = 0.003                 # relative


def _truth(cam, px, k):
    """Pixels (n, 2) after k rotation steps of the pixels px (n, 2) of frame 0."""
    _, d = cam.unproject(px)
    return cam.project(d @ rotation_about(AXIS, -k * ANGLE).T)


@pytest.fixture(scope="module", params=["pinhole", "fisheye", "parabolic", "hyperbolic"])
def rotation(request):
    cam = make_camera(request.param, SIZE, seed=2)
    seq = render_sequence(cam, SCENE, Motion.rotation(AXIS, ANGLE), 4)
    return cam, seq, motion_flow(seq.images, "rotation", "rot1", step=16.0)


def test_hops_follow_the_true_flow(rotation):
    cam, _, mf = rotation
    hops = [c for c in mf.curves if c.hops]
    assert len(hops) >= 5
    single = [np.linalg.norm(c.pixels[1:] - _truth(cam, c.pixels[:-1], 1), axis=1) for c in hops]
    e = np.concatenate(single)
    assert np.median(e) < 0.15 and np.percentile(e, 95) < HOP_TOL


def test_closed_chains_drift_little_over_a_revolution(rotation):
    """Away from the image border (DIS's patches are cut there: single hops of up to
    0.4 px error, which add up along a curve)."""
    cam, _, mf = rotation
    w, h = SIZE
    inner = [c for c in mf.curves if c.closed and (c.pixels.min(axis=0) > 24).all()
             and (c.pixels.max(axis=0) < (w - 25, h - 25)).all()]
    assert len(inner) >= 3
    for c in inner:
        _, d = cam.unproject(c.pixels[:1])
        k = np.arange(len(c.pixels))
        truth = cam.project(np.einsum("kab,b->ka", np.array([rotation_about(AXIS, -j * ANGLE) for j in k]), d[0]))
        assert np.median(np.linalg.norm(c.pixels - truth, axis=1)) < 1.0


def test_theta_from_hop_counts_and_the_centre_pixel(rotation):
    cam, _, mf = rotation
    assert mf.theta is not None and abs(mf.theta / ANGLE - 1) < THETA_TOL
    counts = [c.hop_count for c in mf.curves if c.closed]
    assert np.median(np.abs(np.array(counts) - 57.3)) < 0.2
    axis_px = cam.project(AXIS[None] / np.linalg.norm(AXIS))[0]
    assert np.linalg.norm(mf.centre - axis_px) < CENTRE_TOL


def test_closed_curves_are_fitted_by_ellipses_near_the_centre(rotation):
    cam, _, mf = rotation
    closed = [c for c in mf.curves if c.closed]
    assert all(c.fit is not None for c in mf.curves)
    small = [c for c in closed if np.ptp(c.pixels, axis=0).max() < 80]
    assert small and all(c.fit.form == "ellipse" and c.fit.rms < 0.5 for c in small)


def test_a_centre_in_an_untextured_area_comes_from_the_closed_curves():
    cam = make_camera("pinhole", SIZE, seed=2)
    seq = render_sequence(cam, SCENE, Motion.rotation(AXIS, ANGLE), 3)
    axis_px = cam.project(AXIS[None] / np.linalg.norm(AXIS))[0]
    u, v = np.meshgrid(np.arange(SIZE[0]), np.arange(SIZE[1]))
    images = seq.images.copy()
    images[:, np.hypot(u - axis_px[0], v - axis_px[1]) < 25] = 128
    flows = step_flows(images)
    assert flow_fixed_point(flows[0].forward) is None
    mf = motion_flow(images, "rotation", "rot1", step=16.0)
    assert sum(c.closed for c in mf.curves) >= 3
    assert np.linalg.norm(mf.centre - axis_px) < 1.5
    assert np.linalg.norm(rotation_centre(list(mf.curves)) - axis_px) < 1.5


@pytest.mark.parametrize("kind", ["pinhole", "fisheye"])
def test_translation_curves_pass_through_the_focus_of_expansion(kind):
    opts = {"k1": 0.0, "k2": 0.0} if kind == "pinhole" else {}
    cam = make_camera(kind, SIZE, seed=1, **opts)
    t = np.array([0.25, -0.15, 1.0])
    seq = render_sequence(cam, SCENE, Motion.translation(t, 0.12), 3)
    mf = motion_flow(seq.images, "translation", "tr1", step=20.0)
    foe = cam.project(t[None])[0]
    assert mf.theta is None and len(mf.curves) >= 5
    assert np.linalg.norm(mf.centre - foe) < 1.5
    assert all(not c.hops for c in mf.curves)             # densified by the 2-step flow
    forms = {c.fit.form for c in mf.curves if c.fit is not None and len(c.pixels) > 20}
    if kind == "pinhole":
        lines = [c for c in mf.curves if c.fit is not None and c.fit.form == "line"]
        assert len(lines) >= 0.8 * len(mf.curves) and np.median([c.fit.rms for c in lines]) < 0.2
    else:
        assert "spline" in forms


def test_fusion_extends_chains_without_drifting():
    cam = make_camera("fisheye", SIZE, seed=2)
    seq = render_sequence(cam, SCENE, Motion.rotation(AXIS, ANGLE), 4)
    F = [f.forward for f in step_flows(seq.images)]
    starts = np.array([[cam.cx + r, cam.cy] for r in (25.0, 45.0, 65.0)])
    for fuse in (False, True):
        for c in hop_chains(starts, F, 200, close=True, fuse=fuse):
            k = len(c.pixels) - 1
            assert c.hop_count is not None and abs(c.hop_count - 57.3) < 0.5
            assert np.linalg.norm(c.pixels[-1] - _truth(cam, c.pixels[:1], k)[0]) < 2.0


def test_theta_from_hop_counts_drops_outliers():
    assert theta_from_hop_counts([]) is None
    th = theta_from_hop_counts([40.0, 40.1, 39.9, 40.05, 80.0, 20.0])
    assert abs(th - 2 * np.pi / 40.0) < 2e-3 * th


def test_progress_and_cancel(rotation):
    _, seq, _ = rotation
    calls = []
    motion_flow(seq.images[:2], "rotation", "r", step=40.0, progress=lambda d, t, m: calls.append((d, t)))
    assert calls and calls[-1][0] == calls[-1][1]
    with pytest.raises(Cancelled):
        motion_flow(seq.images[:2], "rotation", "r", cancel=lambda: True)


def test_bad_input_is_refused_with_one_line_reasons():
    rng = np.random.default_rng(0)
    tex = rng.integers(0, 255, (64, 80)).astype(np.uint8)
    flat = np.full((64, 80), 128, np.uint8)
    cases = [lambda: motion_flow([tex], "rotation", "r"),
             lambda: motion_flow([tex, tex[:, :70]], "rotation", "r"),
             lambda: motion_flow([flat, flat], "rotation", "r"),
             lambda: motion_flow([tex, tex], "spin", "r"),
             lambda: motion_flow([tex, tex], "rotation", ""),
             lambda: hop_chains([[1.0, 2.0]], [np.zeros((8, 8, 2), np.float32)], max_hops=0),
             lambda: FlowCurve(np.zeros((1, 2)), "r"),
             lambda: FlowCurve(np.zeros((3, 2)), "r", hop_count=0.5),
             lambda: CurveFit("circle", np.zeros(3), 0.0),
             lambda: CurveFit("ellipse", np.zeros(3), 0.0),
             lambda: MotionFlow("r", "spin", ()),
             lambda: MotionFlow("r", "rotation", (), centre=(1.0,)),
             lambda: MotionFlow("r", "rotation", (), theta=-1.0)]
    for case in cases:
        with pytest.raises(SelfCalibrationError) as err:
            case()
        assert isinstance(err.value, RaycalError) and "\n" not in str(err.value)


@pytest.mark.parametrize("seed", [0, 1])
def test_image_noise_degrades_gracefully(seed):
    cam = make_camera("fisheye", SIZE, seed=seed)
    seq = render_sequence(cam, SCENE, Motion.rotation(AXIS, ANGLE), 3, noise_sigma=4.0, seed=seed)
    mf = motion_flow(seq.images, "rotation", "rot1", step=16.0)
    assert abs(mf.theta / ANGLE - 1) < 2 * THETA_TOL
    assert np.linalg.norm(mf.centre - cam.project(AXIS[None] / np.linalg.norm(AXIS))[0]) < 2 * CENTRE_TOL
    e = np.concatenate([np.linalg.norm(c.pixels[1:] - _truth(cam, c.pixels[:-1], 1), axis=1)
                        for c in mf.curves if c.hops])
    assert np.percentile(e, 95) < 2 * HOP_TOL


def test_a_sideways_translation_seen_beyond_180_degrees_gives_its_focus_of_expansion():
    """Both the focus of expansion and that of contraction are in the image; the flow
    leaves the first one."""
    cam = make_camera("fisheye", SIZE, seed=3)
    t = np.array([1.0, 0.1, 0.05])
    seq = render_sequence(cam, SCENE, Motion.translation(t, 0.1), 2)
    foe, foc = cam.project(np.array([t, -t]))
    assert np.isfinite([foe, foc]).all()
    mf = motion_flow(seq.images, "translation", "side", step=20.0)
    assert np.linalg.norm(mf.centre - foe) < 3.0


def _rotation_flows(shape, centre, theta, k_max):
    """Exact k-step flows (H, W, 2) of an image rotation by k·theta about centre, k = 1 … k_max."""
    h, w = shape
    uv = np.stack(np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float)), axis=-1) - centre
    out = []
    for k in range(1, k_max + 1):
        c, s = np.cos(k * theta), np.sin(k * theta)
        out.append(np.stack([c * uv[..., 0] - s * uv[..., 1], s * uv[..., 0] + c * uv[..., 1]], -1) - uv)
    return out


def test_a_chain_stops_at_a_mismatched_hop_instead_of_jumping():
    """Where every k-step flow sends a pixel 3 hops back (DIS failing consistently near a
    fisheye's image circle), the chain stops there: no hop turns back."""
    centre, theta = np.array([100.0, 100.0]), np.radians(5)
    F = _rotation_flows((200, 200), centre, theta, 4)
    bad = (slice(95, 115), slice(55, 75))                  # about (65, 105): 35 px left of the centre
    back = _rotation_flows((200, 200), centre, -3 * theta, 1)[0]
    for f in F:
        f[bad] = back[bad]
    (good,) = hop_chains([[140.0, 100.0]], [f.copy() for f in _rotation_flows((200, 200), centre, theta, 4)],
                         200, close=True)
    assert good.hop_count is not None and abs(good.hop_count - 72) < 0.1
    (c,) = hop_chains([[140.0, 100.0]], F, 200, close=True)
    d = np.diff(c.pixels, axis=0)
    assert c.hop_count is None and len(c.pixels) < 72
    assert (np.einsum("ij,ij->i", d[:-1], d[1:]) > 0).all()
    assert np.linalg.norm(c.pixels[-1] - [65.0, 100.0]) < 15     # it got to the bad patch
