"""The perspective presenter without a window: a view request is rendered in a worker
and announced; a model that projects by search gets a preview first."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.steps.perspective import PerspectivePresenter  # noqa: E402
from app.steps.perspective.presenter import LIVE_SIZE, PREVIEW_SIZE, exactness_note  # noqa: E402
from core.calib.compare import calibrate  # noqa: E402

ANGLES = {"fov": 90.0, "yaw": 10.0, "pitch": 0.0, "roll": 0.0}


def test_a_request_is_rendered_and_announced(qtbot, ctx, sim_matches):
    ms, _cam = sim_matches
    ctx.state.set_matches(ms)
    ctx.state.set_calibration("pinhole", calibrate(ms, "pinhole"))
    p = PerspectivePresenter(ctx)
    assert p.kind() == "central" and p.why_no_view() == "" and p.new_model() and not p.new_model()
    img = np.tile(np.arange(640, dtype=np.uint8)[None, :, None] % 251, (480, 1, 3))
    shown = []
    p.rendered.connect(lambda req, res: shown.append((req, res)))
    p.request(img, ANGLES, "plane", 0.0)
    qtbot.waitUntil(p.up_to_date, timeout=30_000)
    req, (view, fp, frac, scene) = shown[-1]
    assert req.size == LIVE_SIZE and req.yaw == 10.0 and scene is None
    assert view.shape == (480, 640, 3) and 0.5 < frac <= 1.0
    assert fp.shape[1] == 2 and np.isfinite(fp).any()
    assert ctx.state.settings["perspective"] == ANGLES
    assert all(r.size != PREVIEW_SIZE for r, _ in shown)  # a parametric model: no preview


def test_the_note_of_a_noncentral_view():
    note = exactness_note("axial", "plane", 15.0)
    assert note.startswith("Axial camera") and "plane at depth 15" in note and note.endswith(".")


def test_central_generic_models_render_the_full_view_at_once():
    """Parametric and central generic models (inverse table) skip the coarse preview;
    axial and non-central generic models (search) get it."""
    from app.steps.perspective.presenter import renders_at_once
    from core.models import GenericModel
    from core.sim import camera_geometry, make_camera

    def generic(kind):
        cam = make_camera(kind)
        uu, vv = np.meshgrid(np.linspace(0, 639, 20), np.linspace(0, 479, 15))
        px = np.column_stack([uu.ravel(), vv.ravel()])
        o, d = cam.unproject(px)
        ok = np.isfinite(d).all(axis=1)
        g = camera_geometry(cam)
        return GenericModel(px[ok], o[ok], d[ok], cam.image_size, kind=g["kind"],
                            center=g.get("center"), axis_point=g.get("axis_point"),
                            axis_dir=g.get("axis_dir"))

    assert renders_at_once(make_camera("fisheye")) and renders_at_once(generic("fisheye"))
    assert not renders_at_once(generic("spherical-axial"))
    assert not renders_at_once(generic("hyperbolic-offaxis"))


def _sparse_generic():
    """A central generic model from a fisheye's rays at scattered pixels ~25 px apart,
    their directions off by ~3 mrad (~1 px), like a calibration from chessboard corners:
    its interpolated ray field bends at every corner, smooth only in C1."""
    from core.models import GenericModel
    from core.sim import make_camera

    cam = make_camera("fisheye")
    rng = np.random.default_rng(2)
    uu, vv = np.meshgrid(np.arange(30, 610, 25.0), np.arange(30, 450, 25.0))
    px = np.column_stack([uu.ravel(), vv.ravel()]) + rng.uniform(-6, 6, (uu.size, 2))
    o, d = cam.unproject(px)
    ok = np.isfinite(d).all(axis=1)
    d = d[ok] + 3e-3 * rng.standard_normal((ok.sum(), 3))
    return GenericModel(px[ok], o[ok], d, cam.image_size, kind="central", center=np.zeros(3))


@pytest.mark.parametrize("yaw", [0.0, 40.0])
def test_the_interactive_map_of_a_generic_model_is_within_its_stated_error(yaw):
    from app.steps.perspective.presenter import INTERACTIVE_TOL
    from core.synth import PinholeView, perspective_map

    model = _sparse_generic()
    view = PinholeView.make(LIVE_SIZE, fov=120, yaw=yaw)
    quick = perspective_map(model, view, tol=INTERACTIVE_TOL, cache=None)
    exact = perspective_map(model, view, step=1, cache=None)
    both = quick.valid & exact.valid
    assert both.sum() > 0.99 * exact.valid.sum() > 0.2 * exact.valid.size
    err = np.hypot(quick.map_x - exact.map_x, quick.map_y - exact.map_y)[both]
    assert np.percentile(err, 99) < 0.3 and np.median(err) < 0.05


def test_a_generic_model_shows_the_interactive_view_then_the_full_one(qtbot, ctx, sim_matches):
    from app.steps.perspective.presenter import INTERACTIVE_TOL
    from core.calib.result import Calibration

    ms, _cam = sim_matches
    ctx.state.set_matches(ms)
    cal = calibrate(ms, "pinhole")
    ctx.state.set_calibration("generic-central", Calibration(**{**cal.__dict__, "model": _sparse_generic()}))
    ctx.state.choose("generic-central")
    p = PerspectivePresenter(ctx)
    img = np.tile(np.arange(640, dtype=np.uint8)[None, :, None] % 251, (480, 1, 3))
    shown = []
    p.rendered.connect(lambda req, res: shown.append((req, p.up_to_date())))
    p.request(img, ANGLES, "plane", 0.0)
    qtbot.waitUntil(p.up_to_date, timeout=30_000)
    (first, fresh), (last, done) = shown[0], shown[-1]
    assert first.tol == INTERACTIVE_TOL and first.size == LIVE_SIZE and not fresh
    assert last.tol is None and last.size == LIVE_SIZE and done
