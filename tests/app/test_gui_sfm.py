"""Step "Structure from motion": a simulated pinhole + fisheye pair of a house reconstructed
in the background (the motion and the shape recovered), the match edits through the editor
with undo / redo from the window's Edit menu, planarity and orthogonality of point subsets,
the exports, and bad input shown as one-line messages."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.steps.sfm.presenter import View  # noqa: E402
from core.io.ply import read_ply  # noqa: E402
from core.sfm.match_edits import MANUAL, PairMatches  # noqa: E402
from core.sim.sfm_scenes import sfm_scene  # noqa: E402

WALL_A, WALL_B = 0, 1          # two perpendicular walls of the house (see sfm_scene)


def angle_deg(R):
    return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


@pytest.fixture(params=[(("pinhole", "fisheye"), 0.3)])
def scene(request):
    cameras, noise = request.param
    return sfm_scene(cameras, scene="house", n_points=80, noise_px=noise, seed=3)


@pytest.fixture
def page(win, scene):
    """The step with the scene's two views (blank images) and its matches by point id."""
    p = win.page["sfm"]
    assert not p.showing_content() and "calibrated cameras" in p.empty_label.text()
    win.go_to("sfm")
    views = [View(np.zeros(m.image_size[::-1], np.uint8), m, f"view {k}", "simulator")
             for k, m in enumerate(scene.models)]
    p.presenter.set_views(views)
    both = scene.seen.all(0)
    p.presenter.set_pair_matches(PairMatches.from_pixels((0, 1), scene.pixels[0][both],
                                                         scene.pixels[1][both]))
    p.scene_index = np.flatnonzero(both)       # match i is scene point scene_index[i]
    assert p.showing_content() and len(p.editor.status) == both.sum() >= 40
    return p


def reconstruct(page, qtbot):
    rc = page.run_control
    rc.run_btn.click()
    assert rc.cancel_btn.isEnabled() and not rc.run_btn.isEnabled()
    qtbot.waitUntil(lambda: not page.presenter.control.busy(), timeout=300_000)
    assert rc.run_btn.isEnabled()


# exact without noise; with 0.3 px the pair's two-view BA is off by a few degrees (its
# ray-point cost, core/sfm): the step must only pass the data through faithfully
TOLERANCE = {0.0: (1e-4, 1e-6), 0.3: (5.0, 0.05)}     # rotation (deg), relative distances


@pytest.mark.parametrize("scene", [(("pinhole", "fisheye"), 0.0), (("pinhole", "fisheye"), 0.3),
                                   (("stereo", "fisheye"), 0.0)], indirect=True)
def test_reconstruction_recovers_the_motion_and_the_shape(page, qtbot, win, scene):
    reconstruct(page, qtbot)
    assert not [m for m in win.messages if m[0] == "error"]
    rec, _ = page.presenter.result
    rot, dist = TOLERANCE[scene.noise_px]
    assert angle_deg(rec.R[1] @ scene.R[1].T) < rot
    t_true = scene.t[1] / np.linalg.norm(scene.t[1])
    assert rec.t[1] @ t_true / np.linalg.norm(rec.t[1]) > np.cos(np.radians(3 * rot))
    central = all(m.kind == "central" for m in scene.models)
    assert rec.scale_known is not central
    if not central:                              # a non-central camera: the metric baseline
        assert np.linalg.norm(rec.t[1]) == pytest.approx(np.linalg.norm(scene.t[1]), rel=1e-4)
    # the shape up to scale (two central cameras): pairwise distances
    rows = np.searchsorted(rec.point_ids, np.arange(len(page.scene_index)))
    P, T = rec.points[rows], scene.points[page.scene_index]
    ok = np.isfinite(P).all(1)                   # a point may be left out under noise
    assert ok.mean() >= 0.95
    P, T = P[ok], T[ok]
    dP, dT = (np.linalg.norm(X[:, None] - X[None], axis=2)[np.triu_indices(len(X), 1)] for X in (P, T))
    dP *= np.sum(dP * dT) / np.sum(dP * dP)
    assert np.mean(np.abs(dP - dT) / dT) < dist
    assert rec.motion.method in page.report.text() and "nullity" in page.report.text()
    assert len(page.cost.getPlotItem().listDataItems()) == 1
    assert page.view3d.last_image is not None or page.view3d.plotter is not None
    assert "points" in page.badge()


def test_edits_go_through_the_editor_and_undo_from_the_edit_menu(page, qtbot, win):
    ed, p = page.editor, page.presenter
    n = len(p.matches())
    page.add_btn.setChecked(True)
    ed.click(*ed.to_view(0, [[100.0, 120.0]])[0])
    ed.click(*ed.to_view(1, [[300.0, 200.0]])[0])
    m = p.matches()
    assert len(m) == n + 1 and m.status[-1] == MANUAL
    assert np.allclose(m.pixels_b[-1], [300, 200]) and len(ed.status) == n + 1
    ed.finish_move(0, 1, *ed.to_view(1, [[50.0, 60.0]])[0])
    assert np.allclose(p.matches().pixels_b[0], [50, 60]) and p.matches().status[0] == MANUAL
    ed.set_selection([1, 2])
    page.del_btn.click()
    assert len(p.matches()) == n - 1
    win.act_undo.trigger()                                   # the deletion
    assert len(p.matches()) == n + 1
    win.act_undo.trigger()                                   # the move
    assert not np.allclose(p.matches().pixels_b[0], [50, 60])
    win.act_undo.trigger()                                   # the addition
    assert len(p.matches()) == n and len(ed.status) == n
    win.act_redo.trigger()
    assert len(p.matches()) == n + 1 and len(ed.status) == n + 1


def test_planarity_and_orthogonality_of_two_walls(page, qtbot, scene):
    reconstruct(page, qtbot)
    planes = scene.planes[page.scene_index]
    for key, wall in (("A", WALL_A), ("B", WALL_B)):
        page.editor.set_selection(np.flatnonzero(planes == wall))
        page.subset_btn[key].click()
        assert page.subset_edit[key].text()
    page.measure_btn.click()
    text = page.measure_text.text()
    assert "A:" in text and "B:" in text and "orthogonality error" in text
    assert (WALL_A, WALL_B) in scene.perpendicular or (WALL_B, WALL_A) in scene.perpendicular
    err = float(text.split("orthogonality error ")[1].split("°")[0])
    assert err < 3.0
    flat = [float(t.split("planarity ")[1].split(" %")[0]) for t in text.splitlines()[:2]]
    assert max(flat) < 1.0
    assert set(page.presenter.subsets) == {"A", "B"}


def test_exports_write_points_and_poses(page, qtbot, tmp_path):
    reconstruct(page, qtbot)
    p = page.presenter
    p.export_points(tmp_path / "points.ply")
    p.export_poses(tmp_path / "poses.json")
    pts, _ = read_ply(tmp_path / "points.ply")
    assert len(pts) == p.report()["n_points"]
    poses = json.loads((tmp_path / "poses.json").read_text())
    assert np.allclose(poses["views"][0]["R"], np.eye(3)) and poses["scale_known"] is False


def test_bad_input_is_a_one_line_message(page, qtbot, win, tmp_path):
    page.presenter.set_pair_matches(PairMatches.from_pixels((0, 1), np.zeros((0, 2)), np.zeros((0, 2))))
    reconstruct(page, qtbot)
    errors = [t for k, t in win.messages if k == "error"]
    assert errors and "\n" not in errors[-1] and "Traceback" not in errors[-1]
    (tmp_path / "bad.json").write_text("{not json")
    page._guard(page.presenter.load_camera, 0, tmp_path / "bad.json")
    assert "not valid JSON" in win.messages[-1][1]
    page._guard(page.presenter.use_session_camera, 0)
    assert "no model in use" in win.messages[-1][1]
    page.subset_edit["A"].setText("0-3, x")
    page.measure_btn.click()
    assert "reconstruct first" in win.messages[-1][1]


def test_cancel_leaves_no_result(page, qtbot, win):
    page.ba_combo.setCurrentText("both")
    page.run_control.run_btn.click()
    page.run_control.cancel_btn.click()
    qtbot.waitUntil(lambda: not page.presenter.control.busy(), timeout=300_000)
    assert page.presenter.result is None
    assert any("cancelled" in t for _k, t in win.messages)
    assert page.run_control.run_btn.isEnabled()
