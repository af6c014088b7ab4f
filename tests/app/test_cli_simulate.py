"""``raycal simulate`` writes correspondences, ground truth and images; bad input → exit 2."""
import csv
import json

import numpy as np
import pytest

import app.cli as cli
from core.models import model_from_dict


@pytest.fixture
def raycal(monkeypatch):
    """``raycal`` restricted to the simulate command (independent of other commands)."""
    monkeypatch.setattr(cli, "COMMANDS", ("simulate",))
    return cli.main


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


@pytest.mark.parametrize("camera", ["fisheye", "rig"])
def test_simulate_writes_exact_correspondences_and_ground_truth(raycal, tmp_path, camera):
    out = tmp_path / "sim"
    rc = raycal(["simulate", "--camera", camera, "--grids", "3", "--noise", "0", "--seed", "4",
                 "-o", str(out), "--no-images"])
    assert rc == 0
    header, rows = read_csv(out / "correspondences.csv")
    assert header == ["image", "u", "v", "X", "Y", "Z", "point_id"]
    truth = json.loads((out / "ground_truth.json").read_text())
    cam = model_from_dict(truth["camera"])
    assert truth["kind"] == cam.kind and truth["camera_type"] == camera
    assert [g["image"] for g in truth["grids"]] == ["grid00", "grid01", "grid02"]
    assert len(rows) == sum(g["n_observations"] for g in truth["grids"])
    poses = {g["image"]: (np.array(g["R"]), np.array(g["t"])) for g in truth["grids"]}
    img = np.array([r[0] for r in rows])
    uv = np.array([[float(r[1]), float(r[2])] for r in rows])
    X = np.array([[float(r[3]), float(r[4]), float(r[5])] for r in rows])
    assert np.array_equal(X[:, 0], np.array([int(r[6]) % 9 for r in rows], float))
    for iid, (R, t) in poses.items():
        m = img == iid
        o, d = cam.unproject(uv[m])                 # noise-free: the rays hit the points
        Xw = X[m] @ R.T + t
        w = Xw - o
        dist = np.linalg.norm(w - np.einsum("ij,ij->i", w, d)[:, None] * d, axis=1)
        assert dist.max() < 1e-8


def test_simulate_noise_outliers_and_dense(raycal, tmp_path):
    out = tmp_path / "noisy"
    assert raycal(["simulate", "--camera", "pinhole", "--grids", "4", "--noise", "0.5",
                   "--outliers", "0.1", "--seed", "1", "-o", str(out), "--no-images"]) == 0
    truth = json.loads((out / "ground_truth.json").read_text())
    assert truth["noise"] == 0.5 and truth["noise_unit"] == "px"
    # 10 % of each grid's observations are displaced; those moved off the sensor are
    # dropped with the noisy points that left it, so a grid keeps at most its share
    for g in truth["grids"]:
        n_out, n = len(g["outliers"]), g["n_observations"]
        assert 0 < n_out <= round(0.1 * n / 0.9) + 1 and n_out >= 0.5 * 0.1 * n
    _, rows = read_csv(out / "correspondences.csv")
    assert all(-0.5 <= float(r[1]) <= 639.5 and -0.5 <= float(r[2]) <= 479.5 for r in rows)
    out = tmp_path / "dense"
    assert raycal(["simulate", "--camera", "spherical", "--grids", "2", "--noise", "0.01",
                   "--dense", "--dense-step", "10", "-o", str(out), "--no-images",
                   "--mode", "translation"]) == 0
    truth = json.loads((out / "ground_truth.json").read_text())
    assert truth["dense"] and truth["noise_unit"] == "target" and truth["mode"] == "translation"
    assert truth["grids"][0]["R"] == truth["grids"][1]["R"]
    header, rows = read_csv(out / "correspondences.csv")
    assert len(rows) > 10 and all(float(r[5]) == 0.0 for r in rows)
    # a dense observation's id names its pixel, not a target point: no point_id column,
    # so that the file imports (one point_id is one target point in every image)
    assert header == ["image", "u", "v", "X", "Y", "Z"]
    from core.io.correspondences import read_correspondences

    ms = read_correspondences(out / "correspondences.csv")
    assert sum(len(im.active()[0]) for im in ms.accepted()) == len(rows)


def test_simulate_renders_images(raycal, tmp_path):
    import cv2

    out = tmp_path / "img"
    assert raycal(["simulate", "--camera", "pinhole", "--grids", "2", "--seed", "2",
                   "--size", "320x240", "-o", str(out)]) == 0
    pngs = sorted(p.name for p in (out / "images").iterdir())
    assert pngs == ["grid00.png", "grid01.png"]
    im = cv2.imread(str(out / "images" / "grid00.png"), cv2.IMREAD_GRAYSCALE)
    assert im.shape == (240, 320) and im.min() < 60 and im.max() > 200   # a board is visible


@pytest.mark.parametrize("args, reason", [
    (["--camera", "potato"], "unknown camera type"),
    (["--camera", "pinhole", "--grids", "0"], "--grids must be >= 1"),
    (["--camera", "pinhole", "--grids", "two"], "--grids must be an integer"),
    (["--camera", "pinhole", "--noise", "-1"], "--noise must be >= 0"),
    (["--camera", "pinhole", "--outliers", "1.5"], "--outliers must be < 1"),
    (["--camera", "pinhole", "--mode", "wobble"], "unknown pose mode"),
    (["--camera", "pinhole", "--size", "10"], "--size must be WxH"),
    (["--camera", "pinhole", "--target", "chessboard:1x1:1"], "chessboard"),
    (["--camera", "pinhole", "--dense", "--outliers", "0.1"], "--outliers applies"),
])
def test_bad_arguments_exit_2_with_one_line(raycal, tmp_path, capsys, args, reason):
    rc = raycal(["simulate", *args, "-o", str(tmp_path / "x"), "--no-images"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and reason in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()
