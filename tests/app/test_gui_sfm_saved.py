"""Step "Structure from motion" saved with the session: edits mark the session dirty; the
views (an image file and an in-memory image), their cameras, the edited matches, the
options and the subset texts come back on reopening; a damaged entry is refused whole."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.main_window import MainWindow  # noqa: E402
from app.steps.sfm.presenter import View  # noqa: E402
from core.sfm.match_edits import MANUAL, OUTLIER, PairMatches  # noqa: E402
from core.sim.sfm_scenes import sfm_scene  # noqa: E402


@pytest.fixture
def make_window(qtbot, tmp_path, monkeypatch):
    monkeypatch.setenv("RAYCAL_HOME", str(tmp_path / "home"))

    def make():
        w = MainWindow(interactive=False, autosave_ms=3_600_000)
        qtbot.addWidget(w)
        w.show()
        return w
    return make


def _edited_step(win, tmp_path):
    """The step with two views of a simulated scene (view 0 from a PNG file), its matches by
    point id, then edited by hand: one added, one moved, two rejected."""
    sc = sfm_scene(("pinhole", "fisheye"), scene="house", n_points=60, noise_px=0.3, seed=2)
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 255, m.image_size[::-1], dtype=np.uint8) for m in sc.models]
    cv2.imwrite(str(tmp_path / "a.png"), images[0])
    p = win.page["sfm"].presenter
    p.set_views([View(images[0], sc.models[0], "a.png", "simulator", str(tmp_path / "a.png")),
                 View(images[1], sc.models[1], "view 1", "simulator")])
    both = sc.seen.all(0)
    p.set_pair_matches(PairMatches.from_pixels((0, 1), sc.pixels[0][both], sc.pixels[1][both]))
    return p, images


def test_edits_mark_dirty_and_the_matches_come_back(make_window, qtbot, tmp_path):
    win = make_window()
    page = win.page["sfm"]
    p, images = _edited_step(win, tmp_path)
    session = tmp_path / "s.raycal"
    assert win.save_to(str(session)) and not win.state.dirty
    p.add_match(10.0, 20.0, 30.0, 40.0)
    assert win.state.dirty                                   # an edit marks the session dirty
    assert win.save_to(str(session)) and not win.state.dirty
    p.move_match(0, 1, 55.5, 66.5)
    p.set_outliers([2, 3], True)
    assert win.state.dirty
    page.ba_combo.setCurrentText("both")
    page.subset_edit["A"].setText("0-9")
    before = p.matches()
    assert win.save_to(str(session))

    win2 = make_window()
    assert win2.open_session(str(session))
    p2, page2 = win2.page["sfm"].presenter, win2.page["sfm"]
    assert not win2.state.dirty and not p2.undo_stack.canUndo()
    m = p2.matches()
    np.testing.assert_allclose(m.pixels_a, before.pixels_a)
    np.testing.assert_allclose(m.pixels_b, before.pixels_b)
    np.testing.assert_array_equal(m.status, before.status)
    assert m.status[-1] == MANUAL and m.status[0] == MANUAL and (m.status[[2, 3]] == OUTLIER).all()
    assert [v.name for v in p2.views] == ["a.png", "view 1"]
    for v, img, old in zip(p2.views, images, p.views):
        np.testing.assert_array_equal(v.image, img)
        X = np.array([[0.3, -0.2, 8.0], [1.0, 0.5, 12.0]])
        np.testing.assert_allclose(v.model.project(X), old.model.project(X), atol=1e-9)
    assert p2.ba == "both" and page2.ba_combo.currentText() == "both"
    assert page2.subset_edit["A"].text() == "0-9"
    assert page2.showing_content() and len(page2.editor.status) == len(before)


def test_a_damaged_entry_is_refused_whole(make_window, qtbot, tmp_path):
    win = make_window()
    _edited_step(win, tmp_path)
    session = tmp_path / "s.raycal"
    assert win.save_to(str(session))
    (tmp_path / "a.png").unlink()                            # the image file is gone
    win2 = make_window()
    assert win2.open_session(str(session))
    assert win2.page["sfm"].presenter.views == []
    errors = [t for k, t in win2.messages if k == "error"]
    assert any("not restored" in t and "a.png cannot be read" in t for t in errors), errors
    assert all("\n" not in t for t in errors)
    doc = json.loads((session / "session.json").read_text())
    doc["settings"]["gui"]["sfm"]["version"] = 99
    (session / "session.json").write_text(json.dumps(doc))
    win3 = make_window()
    assert win3.open_session(str(session))
    assert win3.page["sfm"].presenter.views == []
    assert any("unknown version 99" in t for k, t in win3.messages if k == "error")


def test_the_reconstruction_is_saved_and_shown_again(make_window, qtbot, tmp_path):
    win = make_window()
    page = win.page["sfm"]
    p, _ = _edited_step(win, tmp_path)
    page.ba_combo.setCurrentText("both")
    page.run_control.run_btn.click()
    qtbot.waitUntil(lambda: not p.control.busy(), timeout=300_000)
    assert p.result is not None and not [m for m in win.messages if m[0] == "error"]
    rec, tracks = p.result
    session = tmp_path / "s.raycal"
    assert win.save_to(str(session))

    win2 = make_window()
    assert win2.open_session(str(session))
    p2, page2 = win2.page["sfm"].presenter, win2.page["sfm"]
    assert p2.result is not None and not p2.stale and not win2.state.dirty
    rec2, tracks2 = p2.result
    np.testing.assert_array_equal(rec2.points, rec.points)
    np.testing.assert_array_equal(rec2.R, rec.R)
    np.testing.assert_array_equal(tracks2.pixel, tracks.pixel)
    assert rec2.report() == rec.report() and set(rec2.bundles) == {"ray-point", "reprojection"}
    np.testing.assert_array_equal(rec2.points_of("ray-point"), rec.points_of("ray-point"))
    assert page2.export_ply.isEnabled() and "points" in page2.badge()
    assert p2.rms_px() == pytest.approx(p.rms_px())
    assert "RMS" in page2.report.text()
    p2.add_match(10.0, 20.0, 30.0, 40.0)                    # an edit after the result: stale
    assert p2.stale and win2.save_to(str(session))
    win3 = make_window()
    assert win3.open_session(str(session)) and win3.page["sfm"].presenter.stale

    doc = json.loads((session / "session.json").read_text())
    doc["settings"]["gui"]["sfm"]["result"]["version"] = 7      # a newer reconstruction
    (session / "session.json").write_text(json.dumps(doc))
    win4 = make_window()
    assert win4.open_session(str(session))
    assert win4.page["sfm"].presenter.result is None
    errors = [t for k, t in win4.messages if k == "error"]
    assert any("newer Raycal" in t for t in errors) and all("\n" not in t for t in errors)
    doc["settings"]["gui"]["sfm"]["result"]["version"] = 1
    doc["settings"]["gui"]["sfm"]["result"]["points"] = [1, 2]   # corrupt: not an array
    (session / "session.json").write_text(json.dumps(doc))
    win5 = make_window()
    assert win5.open_session(str(session)) and win5.page["sfm"].presenter.views == []
    assert any("points is not an array" in t for k, t in win5.messages if k == "error")
