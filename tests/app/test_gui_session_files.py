"""Sessions in the window: unsaved-changes title, recovery after a crash, recent list,
and refusal of corrupt or newer-version sessions with a one-line message."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app import paths  # noqa: E402
from app.main_window import MainWindow  # noqa: E402
from core.io.session import Session, save_session  # noqa: E402
from core.matches import ImageMatches, MatchSet  # noqa: E402


@pytest.fixture
def make_window(qtbot, tmp_path, monkeypatch):
    monkeypatch.setenv("RAYCAL_HOME", str(tmp_path / "home"))

    def make():
        w = MainWindow(interactive=False, autosave_ms=3_600_000)
        qtbot.addWidget(w)
        return w
    return make


def small_session(path, n=3):
    ms = MatchSet(target="chessboard:4x3:10mm", image_size=(64, 48))
    for k in range(n):
        px = np.arange(24, dtype=float).reshape(12, 2) + k
        X = np.column_stack([np.arange(12) % 4, np.arange(12) // 4, np.zeros(12)]) * 10.0
        ms.add_image(ImageMatches.new(f"img{k}", px, np.arange(12), X))
    return save_session(path, Session(matches=ms, settings={"target": ms.target}))


def test_title_shows_unsaved_changes_and_save_clears_it(make_window, tmp_path):
    win = make_window()
    assert win.open_session(str(small_session(tmp_path / "a.raycal")))
    assert not win.isWindowModified() and win.windowTitle().startswith("a[*]")
    win.state.set_images(["/nowhere/x.png"])
    assert win.isWindowModified()
    assert win.save_to(str(tmp_path / "b.raycal"))
    assert not win.isWindowModified() and win.windowTitle().startswith("b[*]")
    assert paths.recent_sessions()[:2] == [str((tmp_path / "b.raycal").resolve()),
                                          str((tmp_path / "a.raycal").resolve())]


@pytest.mark.parametrize("damage, phrase", [
    ("garbage", "corrupt"), ("newer", "newer Raycal"), ("no arrays", "corrupt"),
    ("missing", "not a Raycal session"), ("truncated arrays", "corrupt"),
    ("matches null", "corrupt"), ("calibrations list", "corrupt"),
    ("chosen list", "corrupt"), ("image_size strings", "image_size"),
    ("version true", "version")])
def test_bad_sessions_are_refused_with_a_message(make_window, tmp_path, damage, phrase):
    folder = small_session(tmp_path / "s.raycal")
    f = folder / "session.json"
    if damage == "garbage":
        f.write_text("{not json")
    elif damage == "newer":
        tree = json.loads(f.read_text())
        tree["version"] = 99
        f.write_text(json.dumps(tree))
    elif damage == "no arrays":
        for p in folder.glob("arrays-*.npz"):
            p.unlink()
    elif damage == "truncated arrays":
        side = next(folder.glob("arrays-*.npz"))
        side.write_bytes(side.read_bytes()[:100])
    elif damage == "missing":
        f.unlink()
    else:
        tree = json.loads(f.read_text())
        key, value = {"matches null": ("matches", None), "calibrations list": ("calibrations", []),
                      "chosen list": ("chosen", ["pinhole"]), "version true": ("version", True),
                      "image_size strings": (None, ["64", "48"])}[damage]
        if key is None:
            tree["matches"]["image_size"] = value
        else:
            tree[key] = value
        f.write_text(json.dumps(tree))
    win = make_window()
    win.open_demo("ros_fisheye")
    before = list(win.state.image_paths)
    assert not win.open_session(str(folder))
    kind, text = win.messages[-1]
    assert kind == "error" and phrase in text and "\n" not in text
    assert win.state.image_paths == before  # the open session is untouched


def test_unsaved_work_is_recovered_after_a_crash(make_window, tmp_path):
    win = make_window()
    assert win.open_session(str(small_session(tmp_path / "a.raycal")))
    win.state.set_images(["/data/one.png", "/data/two.png"])
    assert win.autosave()
    assert paths.recovery_note()["session"] == str(tmp_path / "a.raycal")
    # the process dies here: no closeEvent, the recovery copy stays
    win2 = make_window()
    assert win2.offer_recovery()
    assert win2.state.image_paths == ["/data/one.png", "/data/two.png"]
    assert win2.state.matches.ids() == ["img0", "img1", "img2"]
    assert win2.isWindowModified()  # recovered work is unsaved until saved
    assert win2.state.path == str(tmp_path / "a.raycal")
    assert win2.save()
    assert paths.recovery_note() is None
    win3 = make_window()
    assert not win3.offer_recovery()


def test_a_clean_close_leaves_no_recovery_file(make_window, tmp_path):
    win = make_window()
    win.open_session(str(small_session(tmp_path / "a.raycal")))
    win.state.set_images(["/data/one.png"])
    win.autosave()
    assert paths.recovery_note() is not None
    win.state.save()
    win.close()
    assert paths.recovery_note() is None


def test_a_damaged_calibration_is_a_note_and_the_rest_opens(make_window, tmp_path):
    folder = small_session(tmp_path / "c.raycal")
    f = folder / "session.json"
    tree = json.loads(f.read_text())
    tree["calibrations"] = {"pinhole": {"model": {"model": "pinhole"}, "image_ids": ["img0"],
                                        "R": "not numbers", "t": [0, 0, 0]}}
    f.write_text(json.dumps(tree))
    win = make_window()
    assert win.open_session(str(folder))
    errors = [t for k, t in win.messages if k == "error"]
    assert any("calibration pinhole not restored" in t and "\n" not in t for t in errors)
    assert win.state.matches.ids() == ["img0", "img1", "img2"] and win.state.calibrations == {}


def test_saving_a_session_another_process_holds_is_a_message(make_window, tmp_path,
                                                             monkeypatch):
    import os
    import subprocess
    import sys
    import textwrap
    from pathlib import Path

    import core.io.session as session_mod

    folder = small_session(tmp_path / "h.raycal")
    win = make_window()
    assert win.open_session(str(folder))
    win.state.set_images(["/data/x.png"])
    root = Path(__file__).resolve().parents[2]
    hold = textwrap.dedent("""
        import sys
        from core.io.session import session_lock
        with session_lock(sys.argv[1]):
            print("held", flush=True)
            sys.stdin.readline()
    """)
    p = subprocess.Popen([sys.executable, "-c", hold, str(folder)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True, cwd=root,
                         env=dict(os.environ, PYTHONPATH=str(root)))
    try:
        assert p.stdout.readline().strip() == "held"
        monkeypatch.setattr(session_mod, "LOCK_TIMEOUT", 0.3)
        assert not win.save()
        kind, text = win.messages[-1]
        assert kind == "error" and f"in use by process {p.pid}" in text
        assert win.isWindowModified()  # the unsaved work is still marked unsaved
    finally:
        p.communicate("\n", timeout=30)
    assert win.save() and not win.isWindowModified()
