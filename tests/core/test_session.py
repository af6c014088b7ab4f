"""Sessions: exact round trip, atomic saves, refusal of corrupt and newer files."""
import json

import numpy as np
import pytest

from core.io.atomic import WriteError, atomic_write_text
from core.io.session import Session, SessionError, load_session, save_session
from core.matches import EDITED, REJECTED, ImageMatches, MatchSet


def _matchset(tmp_path):
    rng = np.random.default_rng(0)
    ms = MatchSet(target="chessboard:9x6:25mm", image_size=(640, 480))
    img = tmp_path / "img0.png"
    img.write_bytes(b"x")
    for k in range(3):
        n = 10 + k
        im = ImageMatches.new(f"img{k}", rng.uniform(0, 600, (n, 2)), np.arange(n),
                              rng.normal(size=(n, 3)), path=str(img) if k == 0 else None,
                              quality={"sharpness": 1.0 / 3.0})
        im.point_status[2] = EDITED
        ms.add_image(im)
    ms["img2"].status = REJECTED
    return ms


def test_round_trip_is_exact(tmp_path):
    ms = _matchset(tmp_path)
    calib = {"model": {"model": "pinhole", "fx": 0.1 + 0.2}, "R": np.eye(3)[None] * 0.7,
             "nested": [np.arange(4.0), {"deep": np.array([np.pi])}]}
    s = Session(ms, calibrations={"pinhole": calib}, chosen="pinhole",
                settings={"fov": 90.0, "window": [1, 2]})
    folder = save_session(tmp_path / "a", s)
    assert folder.name == "a.raycal"
    s2 = load_session(folder)
    assert s2.chosen == "pinhole" and s2.settings == {"fov": 90.0, "window": [1, 2]}
    assert s2.matches.ids() == ms.ids() and s2.matches.target == ms.target
    assert s2.matches.image_size == (640, 480)
    for a, b in zip(ms.images.values(), s2.matches.images.values()):
        for f in ("pixels", "point_ids", "points", "point_status"):
            assert np.array_equal(getattr(a, f), getattr(b, f))
            assert getattr(a, f).dtype == getattr(b, f).dtype
        assert (a.status, a.detection, a.reason, a.quality) == (b.status, b.detection, b.reason, b.quality)
    assert s2.matches["img0"].path == str((tmp_path / "img0.png").resolve())
    c = s2.calibrations["pinhole"]
    assert c["model"]["fx"] == 0.1 + 0.2
    assert np.array_equal(c["R"], calib["R"]) and np.array_equal(c["nested"][1]["deep"], [np.pi])


def test_resave_leaves_one_sidecar_and_no_temporaries(tmp_path):
    ms = _matchset(tmp_path)
    for _ in range(3):
        folder = save_session(tmp_path / "b.raycal", Session(ms))
    names = sorted(p.name for p in folder.iterdir())
    # the lock file stays (removing a lock file races with its next user)
    assert len(names) == 3 and names[0] == ".lock" and names[2] == "session.json"
    assert names[1].startswith("arrays-")


def test_newer_version_is_refused(tmp_path):
    folder = save_session(tmp_path / "c", Session(_matchset(tmp_path)))
    tree = json.loads((folder / "session.json").read_text())
    tree["version"] = 99
    (folder / "session.json").write_text(json.dumps(tree))
    with pytest.raises(SessionError, match="newer Raycal"):
        load_session(folder)


@pytest.mark.parametrize("damage", ["truncate", "not_json", "missing_sidecar", "wrong_format"])
def test_corrupt_session_is_refused(tmp_path, damage):
    folder = save_session(tmp_path / "d", Session(_matchset(tmp_path)))
    f = folder / "session.json"
    if damage == "truncate":
        f.write_text(f.read_text()[:200])
    elif damage == "not_json":
        f.write_bytes(b"\xff\xfe garbage")
    elif damage == "missing_sidecar":
        next(folder.glob("arrays-*.npz")).unlink()
    else:
        f.write_text(json.dumps({"format": "something-else", "version": 1}))
    with pytest.raises(SessionError) as e:
        load_session(folder)
    assert "\n" not in str(e.value)


def test_missing_session_folder(tmp_path):
    with pytest.raises(SessionError, match="not a Raycal session"):
        load_session(tmp_path / "nothing.raycal")


def test_atomic_write_errors_leave_nothing(tmp_path, monkeypatch):
    with pytest.raises(WriteError, match="does not exist"):
        atomic_write_text(tmp_path / "no" / "x.txt", "hi")
    with pytest.raises(WriteError, match="is a folder"):
        atomic_write_text(tmp_path, "hi")
    import core.io.atomic as atomic

    def denied(**kw):
        raise PermissionError(13, "Permission denied")
    monkeypatch.setattr(atomic.tempfile, "mkstemp", denied)
    with pytest.raises(WriteError, match="Permission denied"):
        atomic_write_text(tmp_path / "x.txt", "hi")
    assert list(tmp_path.rglob("*.tmp")) == []


def test_failed_write_keeps_old_file(tmp_path, monkeypatch):
    target = tmp_path / "f.txt"
    atomic_write_text(target, "old")
    import core.io.atomic as atomic

    def boom(src, dst):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(atomic.os, "replace", boom)
    with pytest.raises(WriteError, match="No space left"):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["f.txt"]


def test_update_after_load_reads_the_sidecar_once_and_shares_no_array(tmp_path, monkeypatch):
    import core.io.session as S

    folder = save_session(tmp_path / "c", Session(_matchset(tmp_path)))
    reads = []
    real = S._read_npz
    monkeypatch.setattr(S, "_read_npz", lambda f, n: reads.append(n) or real(f, n))
    s1 = load_session(folder)
    s1.matches["img0"].pixels[0] = -7.0          # the caller's arrays are its own
    seen = []
    S.update_session(folder, lambda s: seen.append(s.matches["img0"].pixels[0].copy()))
    assert len(reads) == 1 and seen[0][0] != -7.0
    # the update wrote a new sidecar: the next load reads that one from the file
    s3 = load_session(folder)
    assert len(reads) == 2 and reads[1] != reads[0]
    assert np.array_equal(s3.matches["img0"].pixels, load_session(folder).matches["img0"].pixels)
