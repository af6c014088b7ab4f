"""``raycal export`` and ``raycal undistort`` on sessions holding simulated calibrations."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from app.cli import main
from core.calib.result import Calibration
from core.io.raytable import load_ray_table
from core.io.session import Session, save_session
from core.models import GenericModel
from core.sim.cameras import make_camera
from core.sim.poses import random_poses
from core.sim.render import render_board
from core.sim.targets import planar_grid
from core.synth import PinholeView, perspective_map
from core.targets.targets import chessboard

SIZE = (320, 240)


def _session(tmp_path, name, model, frame="camera", R=None, t=None):
    if R is None:
        _, pts = planar_grid(6, 5, 1.0)
        R, t = random_poses(model, pts, 2, seed=0)
    cal = Calibration(model=model, frame=frame, image_ids=("a", "b"), R=R, t=t,
                      residuals_px={}, ray_point={}, outliers={})
    return str(save_session(tmp_path / f"{name}.raycal",
                            Session(calibrations={name: cal.to_dict()}, chosen=name)))


@pytest.fixture(scope="module")
def fisheye():
    return make_camera("fisheye", image_size=SIZE, seed=1)


@pytest.fixture(scope="module")
def generic(fisheye):
    uu, vv = np.meshgrid(np.arange(0, SIZE[0], 8.0), np.arange(0, SIZE[1], 8.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = fisheye.unproject(px)
    k = np.isfinite(d).all(axis=1)
    return GenericModel(px[k], o[k], d[k], image_size=SIZE, kind="central", center=np.zeros(3))


def test_export_rays_npz_csv_and_frames(tmp_path, fisheye, capsys):
    s = _session(tmp_path, "fisheye", fisheye)
    assert main(["export", s, "--rays", str(tmp_path / "r.npz"), "--dense"]) == 0
    tab = load_ray_table(tmp_path / "r.npz")
    uu, vv = np.meshgrid(np.arange(SIZE[0], dtype=float), np.arange(SIZE[1], dtype=float))
    _, d = fisheye.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
    np.testing.assert_array_equal(tab["direction_map"], d.reshape(SIZE[1], SIZE[0], 3))
    assert str(tab["frame"]) == "camera" and tab["target_ids"].tolist() == ["a", "b"]
    assert main(["export", s, "--rays", str(tmp_path / "r.csv"), "--frame", "grid:1"]) == 0
    csv = load_ray_table(tmp_path / "r.csv")
    assert len(csv["pixels"]) == np.isfinite(d).all(axis=1).sum()
    assert "wrote" in capsys.readouterr().out


def test_export_model_files(tmp_path, fisheye, generic, capsys):
    s = _session(tmp_path, "fisheye", fisheye)
    for name in ("cam.json", "cam.yaml", "cameras.txt"):
        assert main(["export", s, "--model", str(tmp_path / name)]) == 0
    fs = cv2.FileStorage(str(tmp_path / "cam.yaml"), cv2.FILE_STORAGE_READ)
    np.testing.assert_array_equal(fs.getNode("camera_matrix").mat(), fisheye.camera_matrix())
    fs.release()
    assert "OPENCV_FISHEYE" in (tmp_path / "cameras.txt").read_text()
    # a generic model has no YAML form: refused with the reason, unless converted
    g = _session(tmp_path, "generic-central", generic, frame="grid:0")
    capsys.readouterr()
    assert main(["export", g, "--model", str(tmp_path / "g.yaml")]) == 2
    err = capsys.readouterr().err
    assert "pinhole and fisheye only" in err and "--convert" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "g.yaml").exists()
    assert main(["export", g, "--model", str(tmp_path / "g.yaml"), "--convert", "fisheye"]) == 0
    out = capsys.readouterr().out
    rms = float(out.split("fit RMS ")[1].split(" px")[0])
    assert rms < 0.01
    fs = cv2.FileStorage(str(tmp_path / "g.yaml"), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(fs.getNode("camera_matrix").mat(), fisheye.camera_matrix(),
                               rtol=1e-6)
    fs.release()


@pytest.mark.parametrize("args, message", [
    (["--rays", "{tmp}/missing/r.npz"], "does not exist"),
    (["--rays", "{tmp}/r.txt"], ".npz or .csv"),
    (["--rays", "{tmp}/r.npz", "--frame", "grid:9"], "target poses"),
    (["--model", "{tmp}/m.xml"], "use .json"),
    ([], "nothing to export"),
    (["--calibration", "pinhole", "--rays", "{tmp}/r.npz"], "no calibration 'pinhole'"),
])
def test_export_errors_are_one_line(tmp_path, fisheye, capsys, args, message):
    s = _session(tmp_path, "fisheye", fisheye)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["export", s] + [a.format(tmp=tmp_path) for a in args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_undistort_batch_keeps_format_depth_and_channels(tmp_path, fisheye, capsys):
    s = _session(tmp_path, "fisheye", fisheye)
    R = np.eye(3)
    img, _, _ = render_board(fisheye, R, np.array([-2.5, -2.0, 6.0]), chessboard(6, 5, 1.0))
    src = tmp_path / "in"
    src.mkdir()
    cv2.imwrite(str(src / "grey8.png"), img)
    colour16 = (np.dstack([img, img // 2, 255 - img]).astype(np.uint16) * 257)
    cv2.imwrite(str(src / "colour16.tiff"), colour16)
    cv2.imwrite(str(src / "colour8.jpg"), np.dstack([img] * 3))
    out = tmp_path / "out"
    files = [str(src / n) for n in ("grey8.png", "colour16.tiff", "colour8.jpg")]
    rc = main(["undistort", s, *files, "--fov", "80", "--size", "200x150",
               "--orientation", "10,-5,2", "--interpolation", "bicubic", "--save-map",
               "-o", str(out), "--jobs", "2"])
    assert rc == 0
    view = PinholeView.make((200, 150), fov=80, yaw=10, pitch=-5, roll=2)
    table = perspective_map(fisheye, view)
    g = cv2.imread(str(out / "grey8.png"), cv2.IMREAD_UNCHANGED)
    assert g.dtype == np.uint8 and g.shape == (150, 200)
    np.testing.assert_array_equal(g, table.apply(img, "bicubic"))
    c = cv2.imread(str(out / "colour16.tiff"), cv2.IMREAD_UNCHANGED)
    assert c.dtype == np.uint16 and c.shape == (150, 200, 3)
    np.testing.assert_array_equal(c, table.apply(colour16, "bicubic"))
    j = cv2.imread(str(out / "colour8.jpg"), cv2.IMREAD_UNCHANGED)
    assert j.dtype == np.uint8 and j.shape == (150, 200, 3)
    maps = np.load(out / "undistort_map.npz")
    np.testing.assert_array_equal(maps["map_x"], table.map_x)
    np.testing.assert_allclose(maps["K"], view.K)
    assert "wrote 3 of 3" in capsys.readouterr().out


def test_undistort_reports_bad_images_and_keeps_going(tmp_path, fisheye, capsys):
    s = _session(tmp_path, "fisheye", fisheye)
    cv2.imwrite(str(tmp_path / "good.png"), np.full(SIZE[::-1], 90, np.uint8))
    cv2.imwrite(str(tmp_path / "small.png"), np.zeros((10, 10), np.uint8))
    (tmp_path / "junk.png").write_bytes(b"not an image")
    rc = main(["undistort", s, *(str(tmp_path / n) for n in ("good.png", "small.png", "junk.png")),
               "--size", "64x48", "-o", str(tmp_path / "o")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "2 of 3 images failed" in err and "calibrated at 320x240" in err
    assert "not a readable image" in err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["good.png"]


def test_undistort_noncentral_needs_a_depth(tmp_path, capsys):
    rig = make_camera("rig", image_size=(300, 100))
    s = _session(tmp_path, "rig", rig, frame="grid:0")
    cv2.imwrite(str(tmp_path / "a.png"), np.full((100, 300), 50, np.uint8))
    args = ["undistort", s, str(tmp_path / "a.png"), "--size", "64x48", "-o", str(tmp_path / "o")]
    assert main(args) == 2
    assert "give --depth" in capsys.readouterr().err
    assert main(args + ["--depth", "12"]) == 0
    assert "exact only" in capsys.readouterr().err
    assert cv2.imread(str(tmp_path / "o" / "a.png"), cv2.IMREAD_UNCHANGED).shape == (48, 64)
