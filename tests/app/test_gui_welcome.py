"""The welcome page: what a start without a session shows, its choices, and the recent
sessions (gone or corrupt entries dropped with a message, never a traceback)."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from PySide6.QtCore import Qt  # noqa: E402

from app import paths  # noqa: E402
from app.demo import DEMO_DIR  # noqa: E402
from core.io.correspondences import write_correspondences  # noqa: E402
from core.io.session import Session, save_session  # noqa: E402
from core.matches import ImageMatches, MatchSet  # noqa: E402


def small_session(path, n=2):
    ms = MatchSet(target="chessboard:4x3:10mm", image_size=(64, 48))
    for k in range(n):
        px = np.arange(24, dtype=float).reshape(12, 2) + k
        X = np.column_stack([np.arange(12) % 4, np.arange(12) // 4, np.zeros(12)]) * 10.0
        ms.add_image(ImageMatches.new(f"img{k}", px, np.arange(12), X))
    return str(save_session(path, Session(matches=ms)).resolve())


def write_recent(items) -> None:
    (paths.home() / "recent.json").write_text(json.dumps(items))


def listed(win) -> list[str]:
    lst = win.welcome.recent
    return [lst.item(k).data(Qt.ItemDataRole.UserRole) for k in range(lst.count())
            if lst.item(k).data(Qt.ItemDataRole.UserRole)]


def test_a_start_without_session_shows_the_welcome_page_and_the_demo_opens_from_it(win, qtbot):
    assert win.start() == "welcome" and win.welcome_shown() and win.welcome.isVisible()
    assert win.welcome.demo_sets.count() >= 2
    assert win.welcome.demo_sets.currentData() == "ros_fisheye"
    qtbot.mouseClick(win.welcome.btn_demo, Qt.MouseButton.LeftButton)
    assert not win.welcome_shown() and win.current_step() == "images"
    assert win.state.settings["demo"] == "ros_fisheye" and len(win.state.image_paths) == 10
    win.show_welcome()  # File → Welcome page: another set
    win.welcome.demo_sets.setCurrentIndex(win.welcome.demo_sets.findData("sim_fisheye"))
    qtbot.mouseClick(win.welcome.btn_demo, Qt.MouseButton.LeftButton)
    assert win.state.settings["demo"] == "sim_fisheye" and not win.welcome_shown()


def test_start_opens_a_session_or_the_demo_straight_and_a_bad_session_falls_back(win, tmp_path):
    s = small_session(tmp_path / "a.raycal")
    assert win.start(s) == "session" and not win.welcome_shown() and win.state.path == s
    assert win.start(demo_key="") == "demo" and win.state.settings["demo"] == "ros_fisheye"
    assert win.start(str(tmp_path / "nowhere.raycal")) == "welcome" and win.welcome_shown()
    assert "could not be opened" in win.welcome.note.text()


def test_recent_sessions_are_listed_newest_first_and_open_from_the_page(win, qtbot, tmp_path):
    a, b = small_session(tmp_path / "a.raycal"), small_session(tmp_path / "b.raycal")
    paths.add_recent(a)
    paths.add_recent(b)
    win.show_welcome()
    assert listed(win) == [b, a] and win.welcome.note.text() == ""
    item = win.welcome.recent.item(1)
    win.welcome.recent.itemActivated.emit(item)
    assert win.state.path == a and not win.welcome_shown()
    assert paths.recent_sessions() == [a, b]  # opened: now the newest


def test_gone_and_corrupt_recent_entries_are_dropped_with_a_message(win, tmp_path):
    good = small_session(tmp_path / "good.raycal")
    not_session = tmp_path / "folder"
    not_session.mkdir()
    write_recent([str(tmp_path / "gone.raycal"), 42, good, str(not_session), None])
    win.show_welcome()
    assert listed(win) == [good]
    note = win.welcome.note.text()
    assert "no longer exists" in note and "gone.raycal" in note
    assert "not a session" in note and "42" in note and note.count("dropped") == 4
    assert json.loads((paths.home() / "recent.json").read_text()) == [good]
    win.show_welcome()  # dropped for good: nothing to say the second time
    assert win.welcome.note.text() == "" and listed(win) == [good]


def test_an_unreadable_recent_list_starts_anew_with_a_message(win):
    (paths.home() / "recent.json").write_text("{not json")
    win.show_welcome()
    assert listed(win) == [] and "unreadable" in win.welcome.note.text()
    assert win.welcome.recent.count() == 1  # the "no recent sessions" line
    (paths.home() / "recent.json").write_text(json.dumps({"a": 1}))
    win.show_welcome()
    assert "unreadable" in win.welcome.note.text()


def test_a_recent_session_that_cannot_be_opened_is_dropped_and_named(win, tmp_path):
    bad, good = small_session(tmp_path / "bad.raycal"), small_session(tmp_path / "good.raycal")
    write_recent([bad, good])
    (tmp_path / "bad.raycal" / "session.json").write_text("{not json")
    win.show_welcome()
    assert listed(win) == [bad, good]  # it looks like a session until it is opened
    win.welcome.recent.itemActivated.emit(win.welcome.recent.item(0))
    assert win.welcome_shown() and listed(win) == [good]
    assert "bad.raycal" in win.welcome.note.text() and "cannot be opened" in win.welcome.note.text()
    assert any(level == "error" and "cannot open the session" in text for level, text in win.messages)


def test_file_open_recent_lists_the_sessions_and_names_the_dropped(win, tmp_path):
    good = small_session(tmp_path / "good.raycal")
    write_recent([str(tmp_path / "gone.raycal"), good])
    win.recent_menu.aboutToShow.emit()
    assert [a.text() for a in win.recent_menu.actions()] == [good]
    assert "gone.raycal" in win.status_label.text()
    win.recent_menu.actions()[0].trigger()
    assert win.state.path == good


def test_open_a_folder_of_images_starts_a_session_at_the_images_step(win, qtbot, tmp_path):
    win.show_welcome()
    assert win.open_image_folder(str(DEMO_DIR / "ros_fisheye"))
    assert not win.welcome_shown() and win.current_step() == "images"
    assert len(win.state.image_paths) == 10 and win.state.title == "ros_fisheye"
    empty = tmp_path / "empty"
    empty.mkdir()
    assert not win.open_image_folder(str(empty))
    assert "no images" in win.messages[-1][1]


def test_import_matches_opens_them_at_the_review_step(win, tmp_path, sim_matches):
    ms, _cam = sim_matches
    csv = write_correspondences(tmp_path / "m.csv", ms)
    win.show_welcome()
    assert win.import_matches(str(csv))
    assert not win.welcome_shown() and win.current_step() == "review"
    assert len(win.state.matches) == len(ms)
    assert win.state.matches.n_observations() == ms.n_observations()
    assert win.state.title == "m" and win.state.dirty
    bad = tmp_path / "bad.csv"
    bad.write_text("image,u,v\nx,1,2\n")
    assert not win.import_matches(str(bad))
    assert win.messages[-1][0] == "error" and "cannot import the matches" in win.messages[-1][1]
    assert "\n" not in win.messages[-1][1]
