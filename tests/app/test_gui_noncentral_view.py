"""Step "Perspective views" with an axial or non-central calibration: the page shows the
scene-depth control (plane or sphere, default the median distance of the calibration's
targets from the approximate centre) and the note that the view is exact only at that
depth, renders in the worker, and paints the view ``core.synth.noncentral`` gives for
that depth; a central model keeps the plain view without depth control."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.steps.perspective.presenter import LIVE_SIZE  # noqa: E402
from core.calib.result import Calibration  # noqa: E402
from core.matches import ImageMatches, MatchSet  # noqa: E402
from core.models.generic import GenericModel  # noqa: E402
from core.sim import make_camera, planar_grid  # noqa: E402
from core.sim.cameras import camera_geometry  # noqa: E402
from core.synth import PinholeView  # noqa: E402
from core.synth.noncentral import approximate_center, depth_view_map  # noqa: E402

SIZE = (640, 480)
DISTANCES = (12.0, 15.0, 21.0)  # of the posed targets from the approximate centre: median 15


def generic_of(ctype: str) -> GenericModel:
    """The generic model (rays on an 8 px grid) of a simulator camera, of the camera's kind."""
    cam = make_camera(ctype, image_size=SIZE, seed=0)
    uu, vv = np.meshgrid(np.arange(4.0, SIZE[0], 8.0), np.arange(4.0, SIZE[1], 8.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = cam.unproject(px)
    ok = np.isfinite(o).all(1) & np.isfinite(d).all(1)
    geo = camera_geometry(cam)
    return GenericModel(px[ok], o[ok], d[ok], SIZE, kind=geo["kind"],
                        axis_point=geo.get("axis_point"), axis_dir=geo.get("axis_dir"))


def session(tmp_path, model):
    """(MatchSet with one image file, Calibration whose targets' centres lie at DISTANCES from
    the model's approximate centre, the source image)."""
    rng = np.random.default_rng(1)
    img = cv2.resize(rng.integers(0, 256, (24, 32, 3), dtype=np.uint8), SIZE,
                     interpolation=cv2.INTER_NEAREST)
    path = tmp_path / "src.png"
    cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
    ids, pts = planar_grid(5, 4, 1.0)
    ms = MatchSet(target="chessboard:6x5:1mm", image_size=SIZE)
    ms.add_image(ImageMatches.new("src", np.zeros((len(ids), 2)), ids, pts, path=str(path)))
    for k in range(len(DISTANCES)):
        ms.add_image(ImageMatches.new(f"g{k}", np.zeros((len(ids), 2)), ids, pts))
    c = approximate_center(model)
    dirs = np.array([[0.1, 0.0, 1.0], [-0.2, 0.1, 1.0], [0.0, -0.3, 1.0]])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    R = np.repeat(np.eye(3)[None], len(DISTANCES), axis=0)
    t = c + np.array(DISTANCES)[:, None] * dirs - pts.mean(axis=0)
    cal = Calibration(model=model, frame="grid:0", image_ids=tuple(f"g{k}" for k in range(3)),
                      R=R, t=t, residuals_px={}, ray_point={}, outliers={})
    return ms, cal, img


@pytest.fixture
def win(win, qtbot):
    """The shared window (tests/app/conftest.py); the perspective renderer is let finish."""
    yield win
    page = win.page["perspective"]
    qtbot.waitUntil(lambda: not page.presenter.renderer.busy(), timeout=20_000)


def open_page(win, qtbot, tmp_path, model, name):
    ms, cal, img = session(tmp_path, model)
    st = win.state
    st.set_matches(ms)
    st.set_calibration(name, cal)
    st.choose(name)
    win.go_to("perspective")
    page = win.page["perspective"]
    assert page.showing_content()
    return page, img


def expected_view(model, page, img, surface, depth):
    a = page.angles()
    view = PinholeView.make(LIVE_SIZE, fov=a["fov"], yaw=a["yaw"], pitch=a["pitch"], roll=a["roll"])
    return depth_view_map(model, view, depth, surface).apply(img)


def assert_same_image(got, want):
    diff = np.abs(got.astype(int) - want.astype(int))
    assert got.shape == want.shape and (diff > 2).mean() < 0.002, (diff > 2).mean()


@pytest.mark.slow
@pytest.mark.parametrize("ctype, kind", [("hyperbolic-offaxis", "noncentral"), ("spherical-axial", "axial")])
def test_noncentral_view_has_a_depth_control_and_says_where_it_is_exact(win, qtbot, tmp_path, ctype, kind):
    model = generic_of(ctype)
    assert model.kind == kind
    page, img = open_page(win, qtbot, tmp_path, model, f"generic-{kind}")
    assert page.scene_row.isVisible() and page.note.isVisible()
    assert page.depth.value() == 0.0 and page.depth.text() == "median target distance"
    assert page.presenter.shown_request is None  # the view is made in the worker, not in refresh()
    qtbot.waitUntil(page.presenter.up_to_date, timeout=15_000)
    assert page.look.pixmap is not None and page.look.pixmap.width() == LIVE_SIZE[0]

    # the default: the median distance of the posed targets from the approximate centre
    surface, depth = page.presenter.last_result[3]
    assert surface == "plane" and depth == pytest.approx(15.0, abs=1e-9)
    assert page.depth.value() == pytest.approx(15.0, abs=1e-3)
    note = page.note.text()
    assert "exact only" in note and "plane at depth 15" in note
    assert note.startswith("Axial" if kind == "axial" else "Non-central")
    assert "plane at 15" in page.look.message
    assert page.presenter.last_result[2] > 0.5  # most of the view is imaged
    assert_same_image(page.presenter.last_result[0], expected_view(model, page, img, "plane", 15.0))

    # another surface and depth: a new view for them, and the note follows
    page.surface.setCurrentIndex(page.surface.findData("sphere"))
    page.depth.setValue(40.0)
    qtbot.waitUntil(lambda: page.presenter.up_to_date() and page.presenter.last_result[3] == ("sphere", 40.0), timeout=15_000)
    assert "sphere at depth 40" in page.note.text()
    assert_same_image(page.presenter.last_result[0], expected_view(model, page, img, "sphere", 40.0))
    assert page.gui_state()["surface"] == "sphere" and page.gui_state()["depth"] == 40.0

    # "Median" goes back to the default depth
    page.depth_reset.click()
    qtbot.waitUntil(lambda: page.presenter.up_to_date() and page.presenter.last_result[3][1] != 40.0, timeout=15_000)
    assert page.presenter.last_result[3] == ("sphere", pytest.approx(15.0, abs=1e-9))
    assert page.depth.value() == pytest.approx(15.0, abs=1e-3)


def test_central_model_keeps_the_plain_view(win, qtbot, tmp_path):
    model = make_camera("pinhole", image_size=SIZE, seed=0)
    page, _img = open_page(win, qtbot, tmp_path, model, "pinhole")
    assert not page.scene_row.isVisible() and not page.note.isVisible()
    qtbot.waitUntil(page.presenter.up_to_date, timeout=15_000)
    assert page.presenter.last_result[3] is None and page.presenter.shown_request.scene is None
    assert "depth" not in page.look.message and page.look.pixmap is not None


def test_default_depth_without_targets_scales_with_the_rig():
    """No posed targets: 100 × the RMS distance of the ray origins from the centre, so a rig
    twice as wide gets a scene twice as far; a single viewpoint falls back to 1."""
    from app.steps.perspective.presenter import default_depth

    m = generic_of("hyperbolic-offaxis")
    wide = GenericModel(m.pixels, 2.0 * m.origins, m.directions, SIZE, kind="noncentral")
    none = np.zeros((0, 3))
    d1 = default_depth(m, approximate_center(m), none)
    d2 = default_depth(wide, approximate_center(wide), none)
    assert d1 > 0 and d2 == pytest.approx(2.0 * d1, rel=1e-6)
    pin = make_camera("pinhole", image_size=SIZE, seed=0)
    assert default_depth(pin, np.zeros(3), none) == 1.0
