"""Model files: exact JSON round trips for every model, OpenCV YAML read by cv2.FileStorage,
COLMAP camera lines, and clear refusals where a format cannot hold the model."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from core.io.atomic import WriteError
from core.io.model_io import (ModelFileError, colmap_line, load_model, model_json, save_model)
from core.models import FisheyeModel, GenericModel, PinholeModel, UnifiedModel
from core.sim.cameras import make_camera

PINHOLE = PinholeModel(fx=801.123456789, fy=799.5, cx=639.3, cy=358.7, k1=-0.21, k2=0.047,
                       p1=1e-4, p2=-2e-4, k3=0.0, image_size=(1280, 720))
FISHEYE = FisheyeModel(fx=300.1, fy=300.7, cx=641.2, cy=479.9, k1=0.021, k2=-0.0051,
                       k3=0.00072, k4=-0.0001, image_size=(1280, 960))


def _generic():
    fe = make_camera("fisheye", image_size=(64, 48), seed=1)
    uu, vv = np.meshgrid(np.arange(0, 64, 4.0), np.arange(0, 48, 4.0))
    px = np.column_stack([uu.ravel(), vv.ravel()]) + 0.123456789
    o, d = fe.unproject(px)
    k = np.isfinite(d).all(axis=1)
    return GenericModel(px[k], o[k], d[k], image_size=(64, 48), kind="central",
                        center=np.zeros(3))


@pytest.mark.parametrize("model", [
    PINHOLE, FISHEYE, make_camera("fisheye", seed=2), make_camera("hyperbolic", seed=3),
    make_camera("spherical", seed=1), make_camera("rig"), _generic()],
    ids=["pinhole", "fisheye", "fisheye-theta_max", "unified", "mirror", "rig", "generic"])
def test_json_round_trip_is_exact(model, tmp_path):
    save_model(tmp_path / "m.json", model)
    back = load_model(tmp_path / "m.json")
    assert type(back) is type(model)
    assert back.to_dict() == model.to_dict()
    assert json.loads(model_json(model)) == json.loads(json.dumps(model.to_dict()))
    px = np.array([[20.5, 17.25], [30.0, 30.0]])
    o1, d1 = model.unproject(px)
    o2, d2 = back.unproject(px)
    np.testing.assert_array_equal(d1, d2)


@pytest.mark.parametrize("model", [PINHOLE, FISHEYE, make_camera("fisheye", seed=5)],
                         ids=["pinhole", "fisheye", "fisheye-theta_max"])
def test_yaml_is_read_by_opencv_with_the_same_intrinsics(model, tmp_path):
    path = tmp_path / "cam.yaml"
    save_model(path, model)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    D = fs.getNode("distortion_coefficients").mat()
    size = fs.getNode("image_size").mat()
    name = fs.getNode("model").string()
    fs.release()
    np.testing.assert_array_equal(K, model.camera_matrix())
    np.testing.assert_array_equal(D.ravel(), model.dist_coeffs())
    assert D.shape == (1, 5 if model.name == "pinhole" else 4)
    assert tuple(size.ravel()) == model.image_size and name == model.name
    assert load_model(path) == model
    # OpenCV projects with the read-back values exactly as the model does
    X = np.array([[0.3, -0.2, 1.0], [-0.5, 0.4, 2.0]])
    if model.name == "pinhole":
        q, _ = cv2.projectPoints(X, np.zeros(3), np.zeros(3), K, D)
    else:
        q, _ = cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, D)
    np.testing.assert_allclose(q.reshape(-1, 2), model.project(X), atol=1e-6)


@pytest.mark.parametrize("model, name", [
    (PINHOLE, "OPENCV"), (FISHEYE, "OPENCV_FISHEYE"),
    (PinholeModel(fx=500, fy=500, cx=319.5, cy=239.5, k1=0.1, k3=-0.01, image_size=(640, 480)),
     "FULL_OPENCV")])
def test_colmap_lines(model, name, tmp_path):
    line = colmap_line(model, camera_id=3)
    f = line.split()
    assert f[:4] == ["3", name, str(model.image_size[0]), str(model.image_size[1])]
    p = [float(x) for x in f[4:]]
    assert p[:4] == [model.fx, model.fy, model.cx + 0.5, model.cy + 0.5]   # COLMAP origin
    assert len(p) == {"OPENCV": 8, "OPENCV_FISHEYE": 8, "FULL_OPENCV": 12}[name]
    save_model(tmp_path / "cameras.txt", model)
    back = load_model(tmp_path / "cameras.txt")
    assert type(back) is type(model)
    np.testing.assert_allclose(back.params(), model.params(), rtol=0, atol=1e-12)


def test_colmap_reader_accepts_simple_models_and_picks_cameras(tmp_path):
    path = tmp_path / "cameras.txt"
    path.write_text("# comment\n1 SIMPLE_RADIAL 640 480 500 320.5 240.5 -0.1\n"
                    "2 PINHOLE 100 80 90 91 50 40\n")
    a = load_model(path)
    assert isinstance(a, PinholeModel)
    assert (a.fx, a.fy, a.cx, a.cy, a.k1) == (500, 500, 320, 240, -0.1)
    b = load_model(path, camera_id=2)
    assert (b.fx, b.fy, b.cx, b.cy, b.image_size) == (90, 91, 49.5, 39.5, (100, 80))
    with pytest.raises(ModelFileError, match="no camera 7"):
        load_model(path, camera_id=7)
    path.write_text("1 THIN_PRISM_FISHEYE 640 480 1 2 3 4 5 6 7 8 9 10 11 12\n")
    with pytest.raises(ModelFileError, match="not supported"):
        load_model(path)
    path.write_text("1 OPENCV 640 480 1 2 3\n")
    with pytest.raises(ModelFileError, match="needs 8"):
        load_model(path)


@pytest.mark.parametrize("model", [UnifiedModel(xi=0.8, fx=300, fy=300, cx=320, cy=240,
                                                image_size=(640, 480)), _generic(),
                                   make_camera("rig")], ids=["unified", "generic", "rig"])
@pytest.mark.parametrize("fname", ["cam.yaml", "cameras.txt"])
def test_formats_refuse_models_they_cannot_hold(model, fname, tmp_path):
    with pytest.raises(ModelFileError, match="pinhole and fisheye only"):
        save_model(tmp_path / fname, model)
    assert list(tmp_path.iterdir()) == []


def test_bad_files_and_paths(tmp_path):
    with pytest.raises(ModelFileError, match="use .json"):
        save_model(tmp_path / "cam.xml", PINHOLE)
    with pytest.raises(WriteError, match="does not exist"):
        save_model(tmp_path / "no" / "cam.json", PINHOLE)
    with pytest.raises(ModelFileError, match="does not exist"):
        load_model(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{ not json")
    with pytest.raises(ModelFileError, match="not valid JSON"):
        load_model(tmp_path / "bad.json")
    (tmp_path / "bad2.json").write_text('{"model": "pinhole", "fx": -1}')
    with pytest.raises(ModelFileError, match="bad2.json"):
        load_model(tmp_path / "bad2.json")
    (tmp_path / "bad.yaml").write_text("%YAML:1.0\n---\nfoo: 1\n")
    with pytest.raises(ModelFileError, match="camera_matrix"):
        load_model(tmp_path / "bad.yaml")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json", "bad.yaml", "bad2.json"]
