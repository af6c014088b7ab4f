"""The session commands do not lose work: no silent overwrite, calibrations added to the
session as it is on disk when they finish, the fit stored before its cross-validation,
``--report`` checked before the work, and one-line refusals of damaged sessions."""
from __future__ import annotations

import json

import pytest

from app.cli import main
from core.io.session import Session, load_session, save_session


@pytest.fixture
def session(tmp_path, sim_matches):
    ms, _ = sim_matches
    return str(save_session(tmp_path / "S.raycal", Session(matches=ms.copy())))


@pytest.fixture
def csv(tmp_path, sim_matches):
    ms, _ = sim_matches
    rows = ["image,u,v,X,Y,Z,point_id"]
    for im in ms.images.values():
        for (u, v), pid, (X, Y, Z) in zip(im.pixels, im.point_ids, im.points):
            rows.append(f"{im.image_id},{u},{v},{X},{Y},{Z},{pid}")
    p = tmp_path / "m.csv"
    p.write_text("\n".join(rows) + "\n")
    return str(p)


def test_import_matches_refuses_to_overwrite_without_force(tmp_path, csv, capsys):
    out = str(tmp_path / "I.raycal")
    assert main(["import-matches", csv, "-o", out, "--size", "640x480"]) == 0
    assert main(["calibrate", out, "--model", "pinhole", "--no-cv"]) == 0
    capsys.readouterr()
    assert main(["import-matches", csv, "-o", out, "--size", "640x480"]) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "--force" in err and len(err.strip().splitlines()) == 1
    assert "pinhole" in load_session(out).calibrations
    assert main(["import-matches", csv, "-o", out, "--size", "640x480", "--force"]) == 0
    assert load_session(out).calibrations == {}


def test_detect_refuses_to_overwrite_before_detecting(tmp_path, session, capsys):
    img = tmp_path / "a.png"
    img.write_bytes(b"not an image")
    assert main(["detect", str(img), "--target", "chessboard:8x6:25", "-o", session]) == 2
    err = capsys.readouterr().err
    assert "exists" in err and "--force" in err
    assert len(load_session(session).matches) == 6


def test_calibrate_adds_to_the_session_as_it_is_when_it_finishes(session, monkeypatch):
    """Another command stores a calibration while this one fits: both are kept."""
    import core.calib.compare as compare

    real = compare.calibrate

    def fit_while_another_saves(ms, model, **kw):
        calib = real(ms, model, **kw)
        other = load_session(session)
        other.calibrations["fisheye"] = {"stored": "by another process"}
        save_session(session, other)
        return calib
    monkeypatch.setattr(compare, "calibrate", fit_while_another_saves)
    assert main(["calibrate", session, "--model", "pinhole", "--no-cv"]) == 0
    s = load_session(session)
    assert set(s.calibrations) == {"pinhole", "fisheye"}
    assert s.calibrations["fisheye"] == {"stored": "by another process"}


def test_calibrate_refuses_to_store_a_fit_of_replaced_matches(session, monkeypatch, capsys):
    import core.calib.compare as compare

    real = compare.calibrate

    def fit_while_matches_change(ms, model, **kw):
        calib = real(ms, model, **kw)
        other = load_session(session)
        other.matches.images.pop(next(iter(other.matches.images)))
        save_session(session, other)
        return calib
    monkeypatch.setattr(compare, "calibrate", fit_while_matches_change)
    assert main(["calibrate", session, "--model", "pinhole", "--no-cv"]) == 2
    assert "changed while" in capsys.readouterr().err
    assert load_session(session).calibrations == {}


@pytest.mark.parametrize("failure, code", [(KeyboardInterrupt, 130), ("raycal", 2)])
def test_the_fit_is_stored_before_its_cross_validation(session, monkeypatch, capsys,
                                                       failure, code):
    import core.calib.compare as compare
    from core.errors import RaycalError

    def cv_fails(*a, **kw):
        raise KeyboardInterrupt() if failure is KeyboardInterrupt else RaycalError("fold died")
    monkeypatch.setattr(compare, "cross_validate", cv_fails)
    assert main(["calibrate", session, "--model", "pinhole"]) == code
    assert "fit is stored" in capsys.readouterr().err
    s = load_session(session)
    assert "pinhole" in s.calibrations and "cv" not in s.calibrations["pinhole"]
    assert s.chosen == "pinhole"


def test_the_cross_validation_is_added_when_done(session):
    assert main(["calibrate", session, "--model", "pinhole"]) == 0
    cv = load_session(session).calibrations["pinhole"]["cv"]
    assert cv["n_test"] > 0 and 0 < cv["cv_rms_px"] < 1.0


@pytest.mark.parametrize("report, phrase", [("{tmp}/nowhere/r.json", "does not exist"),
                                            ("{tmp}", "is a folder")])
def test_report_path_is_checked_before_the_work(session, tmp_path, monkeypatch, capsys,
                                                report, phrase):
    import core.calib.compare as compare

    def never(*a, **kw):
        raise AssertionError("calibrated although the report cannot be written")
    monkeypatch.setattr(compare, "calibrate", never)
    monkeypatch.setattr(compare, "compare_models", never)
    for cmd in (["calibrate", session, "--model", "pinhole"], ["compare", session]):
        assert main(cmd + ["--report", report.format(tmp=tmp_path)]) == 2
        err = capsys.readouterr().err
        assert phrase in err and len(err.strip().splitlines()) == 1
    assert load_session(session).calibrations == {}


@pytest.mark.parametrize("damage", ["truncated sidecar", "matches null", "calibrations list",
                                    "version true"])
@pytest.mark.parametrize("cmd", [["calibrate", "{s}", "--model", "pinhole", "--no-cv"],
                                 ["export", "{s}", "--rays", "{tmp}/r.npz"]])
def test_damaged_sessions_exit_2_with_one_line(session, tmp_path, capsys, damage, cmd):
    from pathlib import Path

    folder = Path(session)
    f = folder / "session.json"
    tree = json.loads(f.read_text())
    if damage == "truncated sidecar":
        side = folder / tree["arrays"]
        side.write_bytes(side.read_bytes()[:300])
    elif damage == "matches null":
        tree["matches"] = None
    elif damage == "calibrations list":
        tree["calibrations"] = []
    else:
        tree["version"] = True
    f.write_text(json.dumps(tree))
    assert main([a.format(s=session, tmp=tmp_path) for a in cmd]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and ("corrupt" in err or "version" in err)


def test_python_dash_m_app_cli_gives_one_line_errors(tmp_path):
    """``python -m app.cli`` (no installed script) reports user errors as exit 2, one line."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    r = subprocess.run([sys.executable, "-m", "app.cli", "calibrate", str(tmp_path / "no.raycal"),
                        "--model", "pinhole"], capture_output=True, text=True, cwd=root,
                       env=dict(os.environ, PYTHONPATH=str(root)), timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "not a Raycal session" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_export_of_a_damaged_calibration_is_one_line(tmp_path, sim_matches, capsys):
    ms, _ = sim_matches
    s = save_session(tmp_path / "X", Session(ms, calibrations={"pinhole": {
        "model": {"model": "pinhole"}, "image_ids": ["a"], "R": "not numbers", "t": [0, 0, 0]}},
        chosen="pinhole"))
    assert main(["export", str(s), "--rays", str(tmp_path / "r.npz")]) == 2
    err = capsys.readouterr().err
    assert "cannot be read" in err and len(err.strip().splitlines()) == 1
