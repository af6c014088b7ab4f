"""Sessions under concurrent writers, killed writes, odd umasks and malformed files:
the lock, read-modify-write, refusing to overwrite, cleaning leftovers, file modes,
and the loader's structural checks (every bad document is one SessionError)."""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from core.io.session import (Session, SessionBusy, SessionError, SessionExists, load_session,
                             save_session, update_session)
from core.matches import ImageMatches, MatchSet

ROOT = Path(__file__).resolve().parents[2]


def _ms(n_images=2, n=8, seed=0):
    rng = np.random.default_rng(seed)
    ms = MatchSet(target="chessboard:4x2:10mm", image_size=(64, 48))
    for k in range(n_images):
        ms.add_image(ImageMatches.new(f"img{k}", rng.uniform(0, 60, (n, 2)), np.arange(n),
                                      rng.normal(size=(n, 3))))
    return ms


# --- concurrency ---------------------------------------------------------------------------
def _writer(folder: str, who: int, rounds: int, q) -> None:
    """Add one calibration per round (read-modify-write), then check the session loads
    and holds every calibration this process committed so far."""
    try:
        mine = []
        for r in range(rounds):
            key = f"p{who}-r{r}"

            def add(s, key=key, r=r):
                s.calibrations[key] = {"value": np.full(3, float(r)), "who": who}
            update_session(folder, add)
            mine.append(key)
            s = load_session(folder)
            missing = [k for k in mine if k not in s.calibrations]
            if missing:
                q.put(f"process {who} round {r}: lost {missing}")
                return
            if not np.allclose(s.calibrations[key]["value"], r):
                q.put(f"process {who} round {r}: wrong array")
                return
        q.put("ok")
    except Exception as e:  # reported to the parent, which fails the test
        q.put(f"process {who}: {type(e).__name__}: {e}")


def test_concurrent_read_modify_writes_keep_every_addition(tmp_path):
    folder = save_session(tmp_path / "S", Session(_ms()))
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    q = ctx.Queue()
    n_proc, rounds = 4, 12
    procs = [ctx.Process(target=_writer, args=(str(folder), i, rounds, q)) for i in range(n_proc)]
    for p in procs:
        p.start()
    results = [q.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(30)
    assert results == ["ok"] * n_proc
    s = load_session(folder)
    assert set(s.calibrations) == {f"p{i}-r{r}" for i in range(n_proc) for r in range(rounds)}
    assert s.matches.ids() == ["img0", "img1"]
    assert len(list(folder.glob("arrays-*.npz"))) == 1
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def _saver(folder: str, who: int, rounds: int, q) -> None:
    """Whole-session saves racing with loads: every load must succeed."""
    try:
        for r in range(rounds):
            save_session(folder, Session(_ms(seed=who), settings={"who": who, "round": r}))
            s = load_session(folder)
            assert s.settings["who"] in range(3) and len(s.matches) == 2
        q.put("ok")
    except Exception as e:
        q.put(f"process {who}: {type(e).__name__}: {e}")


def test_concurrent_saves_never_leave_a_dangling_sidecar(tmp_path):
    folder = str(tmp_path / "T.raycal")
    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    q = ctx.Queue()
    procs = [ctx.Process(target=_saver, args=(folder, i, 15, q)) for i in range(3)]
    for p in procs:
        p.start()
    results = [q.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(30)
    assert results == ["ok"] * 3
    tree = json.loads((Path(folder) / "session.json").read_text())
    assert [p.name for p in Path(folder).glob("arrays-*.npz")] == [tree["arrays"]]


HOLD = textwrap.dedent("""
    import sys, time
    from core.io.session import session_lock
    with session_lock(sys.argv[1]):
        print("held", flush=True)
        sys.stdin.readline()
""")


def test_a_session_held_by_another_process_is_refused_with_its_pid(tmp_path):
    folder = save_session(tmp_path / "L", Session(_ms()))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    try:
        assert p.stdout.readline().strip() == "held"
        with pytest.raises(SessionBusy, match=f"in use by process {p.pid}") as e:
            save_session(folder, Session(_ms(n_images=1)), timeout=0.3)
        assert "\n" not in str(e.value)
        with pytest.raises(SessionBusy):
            update_session(folder, lambda s: None, timeout=0.3)
        assert len(load_session(folder).matches) == 2  # reading is not blocked
    finally:
        p.communicate("\n", timeout=30)
    save_session(folder, Session(_ms(n_images=1)), timeout=5)  # released: saves again
    assert len(load_session(folder).matches) == 1


def test_update_session_writes_nothing_when_the_change_fails(tmp_path):
    folder = save_session(tmp_path / "U", Session(_ms(), calibrations={"a": {"x": 1}}))
    before = (folder / "session.json").read_bytes()

    def bad(s):
        s.calibrations.clear()
        raise RuntimeError("change failed")
    with pytest.raises(RuntimeError):
        update_session(folder, bad)
    assert (folder / "session.json").read_bytes() == before


# --- overwrite -------------------------------------------------------------------------------
def test_overwrite_false_refuses_an_existing_session(tmp_path):
    folder = save_session(tmp_path / "O", Session(_ms(), calibrations={"pinhole": {"x": 1}}))
    with pytest.raises(SessionExists, match="exists with 1 calibration"):
        save_session(folder, Session(_ms(n_images=1)), overwrite=False)
    s = load_session(folder)
    assert len(s.matches) == 2 and "pinhole" in s.calibrations
    empty = tmp_path / "new.raycal"
    empty.mkdir()  # an empty folder is not a session: no refusal
    save_session(empty, Session(_ms()), overwrite=False)


# --- leftovers and modes ---------------------------------------------------------------------
def test_stale_temporaries_are_removed_at_the_next_load_and_save(tmp_path):
    folder = save_session(tmp_path / "K", Session(_ms()))
    junk = [folder / ".session.json.abc123.tmp", folder / ".arrays-0123456789ab.npz.x1.tmp"]
    for j in junk:
        j.write_bytes(b"half written")
    keep = folder / "notes.txt"
    keep.write_text("mine")
    load_session(folder)
    assert not any(j.exists() for j in junk) and keep.exists()
    for j in junk:
        j.write_bytes(b"half written")
    save_session(folder, Session(_ms()))
    assert not any(j.exists() for j in junk) and keep.exists()


@pytest.mark.skipif(os.name != "posix", reason="file modes are POSIX")
@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_written_files_follow_the_umask(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        folder = save_session(tmp_path / "M", Session(_ms()))
    finally:
        os.umask(old)
    for p in folder.iterdir():
        assert p.stat().st_mode & 0o777 == mode, p.name


# --- malformed documents -------------------------------------------------------------------
def _damage_tree(folder, **fields):
    f = folder / "session.json"
    tree = json.loads(f.read_text())
    for k, v in fields.items():
        if k.startswith("matches."):
            tree["matches"][k.split(".", 1)[1]] = v
        else:
            tree[k] = v
    f.write_text(json.dumps(tree))


@pytest.mark.parametrize("fields, phrase", [
    ({"matches": None}, "matches"), ({"matches": [1, 2]}, "matches"),
    ({"calibrations": []}, "calibrations"), ({"calibrations": {"a": 3}}, "calibrations"),
    ({"chosen": ["pinhole"]}, "chosen"), ({"settings": "x"}, "settings"),
    ({"matches.image_size": ["640", "480"]}, "image_size"),
    ({"matches.image_size": [640]}, "image_size"),
    ({"matches.images": {"a": 1}}, "images"), ({"matches.images": [3]}, "images"),
    ({"version": True}, "version"), ({"version": "1"}, "version"), ({"version": 0}, "version"),
    ({"arrays": "../../elsewhere.npz"}, "sidecar"), ({"arrays": 7}, "sidecar"),
])
def test_wrongly_typed_fields_are_one_session_error(tmp_path, fields, phrase):
    folder = save_session(tmp_path / "W", Session(_ms()))
    _damage_tree(folder, **fields)
    with pytest.raises(SessionError, match=phrase) as e:
        load_session(folder)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("change, phrase", [
    (lambda im: im.update(pixels=[1.0, 2.0, 3.0]), "rows of 2"),
    (lambda im: im.update(point_ids=[1, 2]), "differ in length"),
    (lambda im: im.update(points="abc"), "not an array"),
    (lambda im: im.update(status=None), "status"),
    (lambda im: im.update(image_id=5), "image_id"),
    (lambda im: im.update(detection=[]), "detection"),
    (lambda im: im.update(extra={"pixels": 1}), "extra"),
    (lambda im: im.update(pixels={"__array__": "nope"}), "missing"),
])
def test_malformed_image_entries_are_one_session_error(tmp_path, change, phrase):
    folder = save_session(tmp_path / "E", Session(_ms()))
    f = folder / "session.json"
    tree = json.loads(f.read_text())
    change(tree["matches"]["images"][0])
    f.write_text(json.dumps(tree))
    with pytest.raises(SessionError, match=phrase):
        load_session(folder)


def test_newer_version_is_refused_before_its_structure_is_read(tmp_path):
    folder = save_session(tmp_path / "N", Session(_ms()))
    (folder / "session.json").write_text(json.dumps(
        {"format": "raycal-session", "version": 2, "matches": "a new layout"}))
    with pytest.raises(SessionError, match="newer Raycal .*format 2.*upgrade"):
        load_session(folder)


@pytest.mark.parametrize("damage", ["truncate", "garbage", "npy", "empty", "flip"])
def test_a_damaged_sidecar_is_one_session_error(tmp_path, damage):
    folder = save_session(tmp_path / "Z", Session(_ms(n_images=3, n=200),
                                                  calibrations={"c": {"R": np.eye(3)}}))
    side = next(folder.glob("arrays-*.npz"))
    data = side.read_bytes()
    if damage == "truncate":
        side.write_bytes(data[: len(data) // 2])
    elif damage == "garbage":
        side.write_bytes(b"PK\x03\x04" + b"\x00" * 64)
    elif damage == "npy":
        np.save(side.with_suffix(".tmp.npy"), np.arange(3))
        side.write_bytes(side.with_suffix(".tmp.npy").read_bytes())
    elif damage == "empty":
        side.write_bytes(b"")
    else:  # a flipped byte in the middle of the compressed data
        mid = len(data) // 2
        side.write_bytes(data[:mid] + bytes([data[mid] ^ 0xFF]) + data[mid + 1:])
    with pytest.raises(SessionError, match="corrupt") as e:
        load_session(folder)
    assert "\n" not in str(e.value)
