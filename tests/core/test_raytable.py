"""Ray tables: dense rays equal unproject everywhere, frames, NPZ/CSV exact round trips,
and clear errors without partial files."""
from __future__ import annotations

import os

import numpy as np
import pytest

from core.calib.result import Calibration
from core.io.atomic import WriteError
from core.io.raytable import (CSV_HEADER, RayTableError, load_ray_table, ray_table,
                              save_ray_table)
from core.models import GenericModel
from core.sim.cameras import make_camera
from core.sim.poses import random_poses
from core.sim.targets import planar_grid


def _calibration(model, R, t, frame):
    ids = tuple(f"img{k}" for k in range(len(R)))
    return Calibration(model=model, frame=frame, image_ids=ids, R=np.asarray(R),
                       t=np.asarray(t), residuals_px={}, ray_point={}, outliers={})


@pytest.fixture(scope="module")
def fisheye_setup():
    """A simulated 200° fisheye (camera frame), its true target poses, and a generic
    central model of it expressed in the frame of the first target (grid:0)."""
    cam = make_camera("fisheye", image_size=(160, 120))
    _, pts = planar_grid(8, 6, 1.0)
    R, t = random_poses(cam, pts, 3, seed=1)
    uu, vv = np.meshgrid(np.arange(0, 160, 4.0), np.arange(0, 120, 4.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = cam.unproject(px)
    k = np.isfinite(d).all(axis=1)
    R0, t0 = R[0], t[0]
    c = R0.T @ (np.zeros(3) - t0)                    # camera centre in grid-0 coordinates
    gen = GenericModel(px[k], np.tile(c, (k.sum(), 1)), d[k] @ R0, image_size=(160, 120),
                       kind="central", center=c)
    Rg = np.einsum("ji,kjl->kil", R0, R)             # R0.T @ R_k
    tg = (t - t0) @ R0                               # R0.T @ (t_k - t0)
    return cam, R, t, gen, Rg, tg, px[k], d[k]


@pytest.mark.parametrize("which", ["parametric", "generic"])
def test_dense_rays_equal_unproject_everywhere(fisheye_setup, which):
    cam, R, t, gen, Rg, tg, _, _ = fisheye_setup
    model, cal = ((cam, _calibration(cam, R, t, "camera")) if which == "parametric"
                  else (gen, _calibration(gen, Rg, tg, "grid:0")))
    table = ray_table(cal, dense=True)
    uu, vv = np.meshgrid(np.arange(160.0), np.arange(120.0))
    o, d = model.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
    np.testing.assert_array_equal(table["origin_map"], o.reshape(120, 160, 3))
    np.testing.assert_array_equal(table["direction_map"], d.reshape(120, 160, 3))
    undefined = np.isnan(table["direction_map"]).any(axis=2)
    assert 0.05 < undefined.mean() < 0.6                     # NaN outside the calibrated area
    assert str(table["kind"]) == "central" and str(table["frame"]) == cal.frame
    assert table["target_ids"].tolist() == list(cal.image_ids)
    np.testing.assert_allclose(np.linalg.norm(table["directions"], axis=1), 1.0, atol=1e-12)


def test_frames_match_ground_truth(fisheye_setup):
    cam, R, t, gen, Rg, tg, px, d_cam = fisheye_setup
    cal = _calibration(gen, Rg, tg, "grid:0")
    own = ray_table(cal)
    assert np.allclose(own["target_R"][0], np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(own["pixels"], px)           # the calibrated pixels
    # grid:1: rays in the coordinates of target 1, from the true camera-frame rays
    g1 = ray_table(cal, frame="grid:1")
    np.testing.assert_allclose(g1["origins"], np.tile(R[1].T @ -t[1], (len(px), 1)), atol=1e-9)
    np.testing.assert_allclose(g1["directions"], d_cam @ R[1], atol=1e-9)
    np.testing.assert_allclose(g1["target_R"][1], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(g1["target_t"][1], 0, atol=1e-9)
    np.testing.assert_allclose(g1["center"], R[1].T @ -t[1], atol=1e-9)
    # camera: centre at the origin, z along the image-centre ray; this fisheye's principal
    # point is the image centre, so it is the simulator's camera frame (up to the
    # interpolation of the image-centre ray between calibrated pixels)
    cf = ray_table(cal, frame="camera")
    np.testing.assert_allclose(cf["center"], 0, atol=1e-9)
    np.testing.assert_allclose(cf["origins"], 0, atol=1e-9)
    np.testing.assert_allclose(cf["directions"], d_cam, atol=1e-4)
    np.testing.assert_allclose(cf["target_R"], R, atol=1e-4)
    np.testing.assert_allclose(cf["target_t"], t, atol=1e-4 * np.abs(t).max())
    with pytest.raises(RayTableError, match="3 target poses"):
        ray_table(cal, frame="grid:3")
    with pytest.raises(RayTableError, match="unknown frame"):
        ray_table(cal, frame="world")


def test_axial_and_noncentral_tables():
    stereo = make_camera("stereo", image_size=(160, 120))
    tab = ray_table(model=stereo, step=5)
    assert str(tab["kind"]) == "axial"
    a, e = tab["axis_point"], tab["axis_dir"]
    assert abs(np.linalg.norm(e) - 1) < 1e-12
    # every ray meets the axis: distance between the two lines is 0
    n = np.cross(tab["directions"], e)
    dist = np.abs(np.einsum("ij,ij->i", tab["origins"] - a, n)) / np.linalg.norm(n, axis=1)
    assert dist.max() < 1e-9
    rig = make_camera("rig", image_size=(150, 100))
    tab = ray_table(model=rig, step=5)
    assert str(tab["kind"]) == "noncentral" and "center" not in tab and "axis_dir" not in tab
    with pytest.raises(RayTableError, match="central model"):
        ray_table(model=rig, frame="camera")


@pytest.mark.parametrize("dense", [False, True])
def test_npz_and_csv_round_trips_are_exact(fisheye_setup, tmp_path, dense):
    _, _, _, gen, Rg, tg, _, _ = fisheye_setup
    table = ray_table(_calibration(gen, Rg, tg, "grid:0"), frame="grid:2", dense=dense)
    save_ray_table(tmp_path / "rays.npz", table)
    back = load_ray_table(tmp_path / "rays.npz")
    assert set(back) == set(table)
    for k in table:
        np.testing.assert_array_equal(back[k], table[k])
        assert back[k].dtype == np.asarray(table[k]).dtype
    save_ray_table(tmp_path / "rays.csv", table)
    text = (tmp_path / "rays.csv").read_text()
    assert text.splitlines()[0] == CSV_HEADER
    back = load_ray_table(tmp_path / "rays.csv")
    if dense:
        assert len(back["pixels"]) == 160 * 120
        np.testing.assert_array_equal(back["directions"], table["direction_map"].reshape(-1, 3))
        np.testing.assert_array_equal(back["origins"], table["origin_map"].reshape(-1, 3))
        np.testing.assert_array_equal(back["pixels"][161], [1.0, 1.0])
    else:
        for k in ("pixels", "origins", "directions"):
            np.testing.assert_array_equal(back[k], table[k])


def test_bad_paths_give_clear_errors_and_no_partial_file(fisheye_setup, tmp_path):
    cam, R, t, _, _, _, _, _ = fisheye_setup
    table = ray_table(_calibration(cam, R, t, "camera"), step=8)
    with pytest.raises(WriteError, match="does not exist"):
        save_ray_table(tmp_path / "missing" / "rays.npz", table)
    (tmp_path / "folder.npz").mkdir()
    with pytest.raises(WriteError, match="is a folder"):
        save_ray_table(tmp_path / "folder.npz", table)
    with pytest.raises(RayTableError, match=".npz or .csv"):
        save_ray_table(tmp_path / "rays.txt", table)
    if os.geteuid() != 0:                      # root may write anywhere
        ro = tmp_path / "readonly"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            with pytest.raises(WriteError, match="cannot write"):
                save_ray_table(ro / "rays.csv", table)
            assert list(ro.iterdir()) == []
        finally:
            ro.chmod(0o755)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder.npz"]
    with pytest.raises(RayTableError, match="does not exist"):
        load_ray_table(tmp_path / "nope.npz")
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    with pytest.raises(RayTableError, match="header"):
        load_ray_table(tmp_path / "bad.csv")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(RayTableError, match="not a readable NPZ"):
        load_ray_table(tmp_path / "bad.npz")


@pytest.mark.parametrize("fail", ["mkstemp", "replace"])
def test_unwritable_folder_leaves_nothing(fisheye_setup, tmp_path, monkeypatch, fail):
    """A folder the process may not write to (simulated: this also runs as root, whom
    permissions do not stop): a one-line error and neither the file nor a temporary."""
    import core.io.atomic as atomic

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    if fail == "mkstemp":
        monkeypatch.setattr(atomic.tempfile, "mkstemp", denied)
    else:
        monkeypatch.setattr(atomic.os, "replace", denied)
    cam, R, t, _, _, _, _, _ = fisheye_setup
    table = ray_table(_calibration(cam, R, t, "camera"), step=8)
    for name in ("rays.npz", "rays.csv"):
        with pytest.raises(WriteError, match="Permission denied") as err:
            save_ray_table(tmp_path / name, table)
        assert "\n" not in str(err.value)
    assert list(tmp_path.iterdir()) == []
