"""Images & target: folders, files and drag-and-drop add images; the target chooser
builds the core's spec strings and reports a bad one; a step without data says what
to do first."""
from __future__ import annotations

import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import QMimeData, QPointF, Qt, QUrl  # noqa: E402
from PySide6.QtGui import QDropEvent  # noqa: E402

from app.demo import DEMO_DIR, demo_sets  # noqa: E402
from app.main_window import MainWindow  # noqa: E402


@pytest.fixture
def win(qtbot, tmp_path, monkeypatch):
    monkeypatch.setenv("RAYCAL_HOME", str(tmp_path / "home"))
    w = MainWindow(interactive=False, autosave_ms=3_600_000)
    qtbot.addWidget(w)
    return w


def test_every_step_without_data_says_what_to_do_first(win):
    for page in win.pages:
        assert not page.showing_content(), page.key
        assert len(page.empty_label.text()) > 30, page.key


def test_demo_sets_are_bundled_with_provenance():
    sets = {s["key"]: s for s in demo_sets()}
    assert {"ros_fisheye", "omnidir_catadioptric", "sim_fisheye", "sim_catadioptric",
            "sim_multicam"} <= set(sets)
    readme = (DEMO_DIR / "README.md").read_text()
    for phrase in ("ros-perception/image_pipeline", "BSD", "omnidirectional_calibration"):
        assert phrase in readme
    size = sum(p.stat().st_size for p in DEMO_DIR.rglob("*") if p.is_file())
    assert size < 10 * 2**20


def test_folder_and_drop_add_images(win, qtbot):
    page = win.page["images"]
    folder = DEMO_DIR / "ros_fisheye"
    assert page.add_paths([folder]) == 10
    assert page.showing_content() and page.list.count() == 10
    assert page.add_paths([folder]) == 0  # nothing twice
    other = sorted((DEMO_DIR / "omnidir_catadioptric").glob("*.jpg"))[:2]
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(p)) for p in other])
    ev = QDropEvent(QPointF(10, 10), Qt.DropAction.CopyAction, mime, Qt.MouseButton.LeftButton,
                    Qt.KeyboardModifier.NoModifier)
    page.dropEvent(ev)
    assert win.state.image_paths[-2:] == [str(p) for p in other]
    assert len(win.state.image_paths) == 12 and win.state.dirty


@pytest.mark.parametrize("spec", ["chessboard:9x6:25mm", "charuco:8x11:30mm:22mm:DICT_5X5_100",
                                  "circles:4x11:20mm", "acircles:4x11:20mm", "chessboard:7x5:1.5in"])
def test_target_chooser_round_trips_spec_strings(win, spec):
    page = win.page["images"]
    page.set_target_spec(spec)
    assert page.target_spec() == spec
    assert page.spec_error.text() == ""
    assert page.spec.text() == spec


@pytest.mark.parametrize("spec, phrase", [
    ("charuco:8x11:30mm:35mm:DICT_5X5_100", "smaller than the square"),
    ("charuco:20x20:30mm:22mm:DICT_4X4_50", "markers")])
def test_a_bad_target_is_reported_with_the_cores_reason(win, spec, phrase):
    page = win.page["images"]
    page.set_target_spec(spec)
    assert page.target_spec() == spec
    assert phrase in page.spec_error.text()
    page.detect()  # refused with the same reason, no job started
    assert not win.runner.busy()


def test_detection_can_be_cancelled_and_leaves_the_session_unchanged(win, qtbot):
    assert win.open_demo("omnidir_catadioptric")
    page = win.page["images"]
    page.detect()
    assert page.run_control.cancel_btn.isEnabled()
    page.run_control.cancel_btn.click()
    qtbot.waitUntil(lambda: not win.runner.busy(), timeout=120_000)
    assert len(win.state.matches) == 0  # no partial result
    assert ("info", "detection cancelled") in win.messages
    assert page.run_control.run_btn.isEnabled() and not page.run_control.cancel_btn.isEnabled()
