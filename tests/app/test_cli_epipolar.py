"""``raycal epipolar PAIR.csv --cameras K1,K2 [--ransac] --report r.json``."""
import json

import numpy as np
import pytest

from app.cli import main
from core.epipolar.synthetic import add_noise, add_outliers, demo_cameras, sample_scene


def write_pair(path, k1, k2, n=80, sigma=0.0, outliers=0.0, seed=0):
    cams = demo_cameras()
    c1, c2 = cams[k1], cams[k2]
    rng = np.random.default_rng(seed)
    _, (p1, p2) = sample_scene([c1, c2], n, rng)
    p1, p2 = add_noise(p1, sigma, rng), add_noise(p2, sigma, rng)
    if outliers:
        p1, p2, _ = add_outliers(p1, p2, outliers, rng, [c1.image_size, c2.image_size])
    np.savetxt(path, np.hstack([p1, p2]), delimiter=",", header="u1,v1,u2,v2", comments="")
    return path


def test_para_persp_with_ransac_report_and_calibration_transfer(tmp_path, capsys):
    csv = write_pair(tmp_path / "pair.csv", "para", "persp", sigma=0.0, outliers=0.25)
    rep = tmp_path / "r.json"
    rc = main(["epipolar", str(csv), "--cameras", "para,persp", "--ransac", "--threshold", "0.05",
               "--report", str(rep), "--para", "230,512,384", "--principal", "320,240",
               "--centre", "512,384"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "F 4x3, rank 2" in out and "epipolar distance" in out
    r = json.loads(rep.read_text())
    assert r["shape"] == [4, 3] and r["n"] == 80 and r["n_inliers"] == 60
    assert r["rms_px"] < 1e-6
    assert abs(r["calibration"]["focal_px"] - 800.0) < 1e-3
    assert abs(r["calibration"]["para"]["r"] - 230.0) < 1e-3
    assert len(r["epipoles1"]) == 2


def test_one_F_para_calibration_is_reported_as_undetermined(tmp_path, capsys):
    csv = write_pair(tmp_path / "pair.csv", "persp", "para")
    assert main(["epipolar", str(csv), "--cameras", "persp,para"]) == 0
    assert "para: not determined: one fundamental matrix leaves" in capsys.readouterr().out


def test_para_division_distortion(tmp_path, capsys):
    csv = write_pair(tmp_path / "pair.csv", "para", "division")
    c = demo_cameras()["division"]
    assert main(["epipolar", str(csv), "--cameras", "para,division", "--distortion-centre",
                 f"{c.cx},{c.cy}", "--image-size", "1280x853", "--report",
                 str(tmp_path / "r.json")]) == 0
    r = json.loads((tmp_path / "r.json").read_text())
    assert abs(r["calibration"]["xi_d"] - c.xi_d) < 1e-6 * abs(c.xi_d)
    assert "corner_distortion_px" in r["calibration"]


@pytest.mark.parametrize("args,msg", [
    (["--cameras", "para"], "--cameras must be two of"),
    (["--cameras", "para,fisheye"], "--cameras must be two of"),
    (["--cameras", "hyper,para"], "hyperbolic"),
    (["--cameras", "para,persp", "--threshold", "0"], "--threshold must be positive"),
])
def test_bad_input_is_a_one_line_error(tmp_path, capsys, args, msg):
    csv = write_pair(tmp_path / "pair.csv", "para", "persp", n=30)
    assert main(["epipolar", str(csv)] + args) == 2
    err = capsys.readouterr().err
    assert msg in err and len(err.strip().splitlines()) == 1


def test_bad_files(tmp_path, capsys):
    assert main(["epipolar", str(tmp_path / "none.csv"), "--cameras", "para,persp"]) == 2
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    assert main(["epipolar", str(bad), "--cameras", "para,persp"]) == 2
    few = tmp_path / "few.csv"
    few.write_text("u1,v1,u2,v2\n1,2,3,4\n5,6,7,8\n")
    assert main(["epipolar", str(few), "--cameras", "para,persp"]) == 2
    err = capsys.readouterr().err
    assert "no such file" in err and "header must contain" in err and "at least 11" in err
