"""``raycal sfm``: the simulated room corner (pinhole + fisheye images, their model JSON
files) reconstructed to points.ply, poses.json and report.json; bad input exits 2 with
one line."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from app.cli import main
from app.steps.sfm.demo import demo_views
from core.io.model_io import save_model
from core.io.ply import read_ply
from core.io.session import Session, save_session
from core.matches import MatchSet


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """(folder, image paths, model paths, true poses) of the step's simulated pair."""
    d = tmp_path_factory.mktemp("sfm")
    images, models, poses = [], [], []
    for k, (img, model, R, t) in enumerate(demo_views()):
        cv2.imwrite(str(d / f"view{k}.png"), img)
        save_model(d / f"cam{k}.json", model)
        images.append(str(d / f"view{k}.png"))
        models.append(str(d / f"cam{k}.json"))
        poses.append((R, t))
    return d, images, models, poses


def angle_deg(R):
    return np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1)))


@pytest.mark.parametrize("ba", ["none", "ray-point"])
def test_sfm_writes_points_poses_and_report(demo, tmp_path, capsys, ba):
    d, images, models, poses = demo
    out = tmp_path / "recon"
    assert main(["sfm", *models, "--images", *images, "-o", str(out), "--ba", ba]) == 0
    pts, _ = read_ply(out / "points.ply")
    report = json.loads((out / "report.json").read_text())
    assert report["n_points"] == len(pts) >= 100
    assert report["motion"]["method"] and report["motion"]["nullity"] >= 2   # two central cameras
    assert report["scale_known"] is False and report["reprojection_rms_px"] < 1.0
    assert report["matches"][0]["views"] == [0, 1] and report["matches"][0]["auto"] >= 100
    assert set(report["bundles"]) == (set() if ba == "none" else {ba})
    if ba != "none":
        b = report["bundles"][ba]
        assert b["iterations"] == len(b["history"]) - 1 and b["history"][-1] <= b["history"][0]
    views = json.loads((out / "poses.json").read_text())["views"]
    assert np.allclose(views[0]["R"], np.eye(3)) and views[1]["registered"]
    assert angle_deg(np.array(views[1]["R"]) @ poses[1][0].T) < 1.0
    t = np.array(views[1]["t"])
    assert t @ poses[1][1] / np.linalg.norm(t) / np.linalg.norm(poses[1][1]) > 0.99
    assert "points" in capsys.readouterr().out


def test_one_camera_serves_every_image_and_must_fit_their_size(demo, tmp_path, capsys):
    import argparse

    from app.commands.sfm import _inputs
    d, images, models, _ = demo
    args = argparse.Namespace(cameras=[models[0]], images=[images[0], images[0]], threshold=2.0,
                              ratio=0.75)
    cams, imgs = _inputs(args)
    assert len(cams) == 2 and cams[0] is cams[1] and imgs[0].shape == (480, 640)
    # the pinhole (640×480) for the fisheye image (1280×960) too: refused by size
    assert main(["sfm", models[0], "--images", *images, "-o", str(tmp_path / "r")]) == 2
    assert "1280×960 px but its camera is 640×480" in capsys.readouterr().err


@pytest.mark.parametrize("args,why", [
    (lambda d, i, m: [m[0], m[1], m[1], "--images", *i], "3 cameras for 2 images"),
    (lambda d, i, m: [*m, "--images", i[0]], "two or more images"),
    (lambda d, i, m: [*m, "--images", i[0], str(d / "none.png")], "does not exist"),
    (lambda d, i, m: [str(d / "nope.json"), m[1], "--images", *i], "does not exist"),
    (lambda d, i, m: [str(d / "empty.raycal"), m[1], "--images", *i], "has no calibration"),
    (lambda d, i, m: [*m, "--images", *i, "--threshold", "-1"], "--threshold"),
])
def test_bad_input_exits_2_with_one_line(demo, tmp_path, capsys, args, why):
    d, images, models, _ = demo
    save_session(d / "empty.raycal", Session(matches=MatchSet(), calibrations={}, chosen=None))
    code = main(["sfm", *args(d, images, models), "-o", str(tmp_path / "r")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and why in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "r").exists()
