"""Absurd sizes and bad numbers on the command line: exit 2 with a one-line reason,
before any allocation (documented limits, docs/conventions.md → Limits), never a
traceback, a hang, or exit 0 with garbage (issue #19)."""
from __future__ import annotations

import json
import time

import cv2
import numpy as np
import pytest

from app.cli import main
from core.calib.result import Calibration
from core.io.session import Session, save_session
from core.sim.cameras import make_camera
from core.sim.poses import random_poses
from core.sim.targets import planar_grid


def _refused(capsys, argv, *words, seconds=10.0):
    t0 = time.perf_counter()
    assert main(argv) == 2
    assert time.perf_counter() - t0 < seconds
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err, err
    return err


@pytest.mark.parametrize("extra,words", [
    (["--target", "chessboard:100000x100000:1"], ["at most 100000 points"]),
    (["--target", "chessboard:8x6:1e308"], ["square size", "too large"]),
    (["--dense", "--dense-step", "0.001"], ["too many dense observations"]),
    (["--size", "20000x20000"], ["--size 20000x20000 is too large"]),
    (["--size", "16000x16000"], ["too large", "pixels"]),
    (["--noise", "1e308"], ["--noise", "too large"]),
])
def test_simulate_refuses_absurd_sizes(tmp_path, capsys, extra, words):
    out = tmp_path / "sim"
    _refused(capsys, ["simulate", "--camera", "pinhole", "--no-images", "-o", str(out)] + extra,
             *words)
    assert not out.exists()


def test_simulate_large_noise_within_the_limit_writes_finite_numbers(tmp_path, capsys):
    out = tmp_path / "sim"
    assert main(["simulate", "--camera", "pinhole", "--no-images", "--noise", "1e5",
                 "-o", str(out)]) == 0
    rows = (out / "correspondences.csv").read_text().splitlines()[1:]
    vals = np.array([[float(x) for x in r.split(",")[1:6]] for r in rows])
    assert np.isfinite(vals).all()


def _csv(tmp_path, rows):
    p = tmp_path / "m.csv"
    p.write_text("image,u,v,X,Y,Z,point_id\n" + "\n".join(rows) + "\n")
    return str(p)


GOOD = [f"a,{10 + i},{20 + 2 * i},{i},0,0,{i}" for i in range(6)]


@pytest.mark.parametrize("bad,size,words", [
    ("a,1,2,9,9,0,9223372036854775808", None, ["point_id", "out of range"]),
    ("a,1e302,2,9,9,0,99", None, ["u = 1e302", "beyond any image"]),
    ("a,5000,2,9,9,0,99", "640x480", ["outside the 640x480 image"]),
    ("a,900000,2,9,9,0,99", None, ["too large", "pass --size"]),
])
def test_import_matches_refuses_out_of_range_values(tmp_path, capsys, bad, size, words):
    argv = ["import-matches", _csv(tmp_path, GOOD + [bad]), "-o", str(tmp_path / "S.raycal")]
    _refused(capsys, argv + (["--size", size] if size else []), *words)
    assert not (tmp_path / "S.raycal").exists()


SIZE = (160, 120)


@pytest.fixture
def calibrated(tmp_path):
    cam = make_camera("fisheye", image_size=SIZE, seed=1)
    _, pts = planar_grid(6, 5, 1.0)
    R, t = random_poses(cam, pts, 2, seed=0)
    cal = Calibration(model=cam, frame="camera", image_ids=("a", "b"), R=R, t=t,
                      residuals_px={}, ray_point={}, outliers={})
    s = str(save_session(tmp_path / "F.raycal",
                         Session(calibrations={"fisheye": cal.to_dict()}, chosen="fisheye")))
    img = tmp_path / "in" / "a.png"
    img.parent.mkdir()
    cv2.imwrite(str(img), np.full((SIZE[1], SIZE[0]), 200, np.uint8))
    return s, str(img)


@pytest.mark.parametrize("extra,words", [
    (["--size", "100000x100000"], ["--size 100000x100000 is too large"]),
    (["--orientation=nan,0,0"], ["--orientation", "finite"]),
    (["--orientation=0,inf,0"], ["--orientation", "finite"]),
    (["--fov", "nan"], ["--fov must be a finite number"]),
])
def test_undistort_refuses_absurd_sizes_and_non_finite_angles(tmp_path, capsys, calibrated,
                                                              extra, words):
    s, img = calibrated
    out = tmp_path / "out"
    _refused(capsys, ["undistort", s, img, "--size", "64x48", "-o", str(out)] + extra, *words)
    assert not (out / "a.png").exists()


def test_undistort_still_works(tmp_path, capsys, calibrated):
    s, img = calibrated
    assert main(["undistort", s, img, "--size", "64x48", "-o", str(tmp_path / "out"),
                 "--orientation=10,0,0"]) == 0
    assert cv2.imread(str(tmp_path / "out" / "a.png"), cv2.IMREAD_UNCHANGED).max() > 0


def _pair(tmp_path):
    from core.epipolar.synthetic import demo_cameras, sample_scene

    cams = demo_cameras()
    _, (p1, p2) = sample_scene([cams["para"], cams["persp"]], 40, np.random.default_rng(0))
    path = tmp_path / "pair.csv"
    np.savetxt(path, np.hstack([p1, p2]), delimiter=",", header="u1,v1,u2,v2", comments="")
    return str(path)


@pytest.mark.parametrize("extra,words", [
    (["--principal", "abc"], ["--principal"]),
    (["--distortion-centre", "abc"], ["--distortion-centre"]),
    (["--image-size", "0x0"], ["--image-size", "positive"]),
    (["--image-size", "100000x100000"], ["--image-size", "too large"]),
    (["--centre", "nan,1"], ["--centre"]),
    (["--para", "1,2"], ["--para"]),
    (["--threshold", "inf"], ["--threshold"]),
])
def test_epipolar_checks_every_option(tmp_path, capsys, extra, words):
    _refused(capsys, ["epipolar", _pair(tmp_path), "--cameras", "para,persp"] + extra, *words)


def test_epipolar_report_is_written_atomically(tmp_path, capsys):
    """No fixed ``REPORT.tmp`` name: a stale one (here a folder) is no obstacle, and no
    temporary is left beside the report."""
    rep = tmp_path / "r.json"
    (tmp_path / "r.json.tmp").mkdir()
    assert main(["epipolar", _pair(tmp_path), "--cameras", "para,persp", "--report",
                 str(rep)]) == 0
    assert json.loads(rep.read_text())["n"] == 40
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pair.csv", "r.json", "r.json.tmp"]
