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
