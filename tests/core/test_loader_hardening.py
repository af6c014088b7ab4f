"""Out-of-range values and damaged files reach the caller as the loader's one error type
with a one-line reason (issue #19): correspondences, ray tables, model YAML, targets."""
from __future__ import annotations

import io
import time

import numpy as np
import pytest

from core.io.correspondences import CorrespondenceError, read_correspondences
from core.io.model_io import ModelFileError, load_model, model_yaml
from core.io.raytable import RayTableError, load_ray_table, ray_table
from core.models import PinholeModel
from core.targets import TargetError, parse_target

CAM = PinholeModel(fx=10.0, fy=10.0, cx=5.5, cy=4.0, image_size=(12, 9))


def _one_line(e) -> str:
    text = str(e.value)
    assert text and "\n" not in text
    return text


def _csv(tmp_path, rows, header="image,u,v,X,Y,Z,point_id"):
    p = tmp_path / "m.csv"
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    return p


def test_point_id_beyond_int64_is_refused(tmp_path):
    p = _csv(tmp_path, ["a,1,2,0,0,0,9223372036854775808"])
    with pytest.raises(CorrespondenceError) as e:
        read_correspondences(p)
    assert "line 2" in _one_line(e) and "point_id" in str(e.value)
    assert read_correspondences(_csv(tmp_path, ["a,1,2,0,0,0,9223372036854775807"]))


@pytest.mark.parametrize("u", ["1e302", "-1e302", "2000000"])
def test_pixels_beyond_any_image_are_refused(tmp_path, u):
    with pytest.raises(CorrespondenceError) as e:
        read_correspondences(_csv(tmp_path, [f"a,{u},2,0,0,0,0", "a,3,4,1,0,0,1"]))
    assert "line 2" in _one_line(e) and "u =" in str(e.value)


def test_pixels_outside_the_given_size_are_refused(tmp_path):
    p = _csv(tmp_path, ["a,1,2,0,0,0,0", "a,5000,4,1,0,0,1"])
    with pytest.raises(CorrespondenceError) as e:
        read_correspondences(p, image_size=(640, 480))
    assert "line 3" in _one_line(e) and "640x480" in str(e.value)
    ms = read_correspondences(_csv(tmp_path, ["a,-0.5,479.5,0,0,0,0", "a,639.5,0,1,0,0,1"]),
                              image_size=(640, 480))
    assert ms.image_size == (640, 480)


def _npz(path, **arrays):
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    path.write_bytes(buf.getvalue())
    return path


def test_truncated_npz_is_refused(tmp_path):
    table = ray_table(model=CAM)
    whole = _npz(tmp_path / "r.npz", **table).read_bytes()
    for cut in (len(whole) // 3, len(whole) - 30):
        (tmp_path / "t.npz").write_bytes(whole[:cut])
        with pytest.raises(RayTableError) as e:
            load_ray_table(tmp_path / "t.npz")
        assert "not a readable NPZ" in _one_line(e)


def test_non_utf8_csv_is_refused(tmp_path):
    (tmp_path / "r.csv").write_bytes(b"u,v,ox,oy,oz,dx,dy,dz\n\xff\xfe1,2\n")
    with pytest.raises(RayTableError) as e:
        load_ray_table(tmp_path / "r.csv")
    assert "UTF-8" in _one_line(e)


@pytest.mark.parametrize("change,reason", [
    (lambda t: t.pop("directions"), "missing entry 'directions'"),
    (lambda t: t.pop("kind"), "missing entry 'kind'"),
    (lambda t: t.__setitem__("origins", t["origins"][:, :2]), "origins must be"),
    (lambda t: t.__setitem__("pixels", t["pixels"][:-1]), "same number of rows"),
    (lambda t: t.__setitem__("target_R", np.zeros((2, 3))), "target_R must be"),
    (lambda t: t.__setitem__("kind", np.array("elliptic")), "kind must be one of"),
    (lambda t: t.__setitem__("center", np.zeros(2)), "center must be"),
    (lambda t: t.__setitem__("directions", np.array(["a"] * len(t["directions"]))),
     "directions must be a numeric array"),
])
def test_npz_with_missing_or_misshapen_entries_is_refused(tmp_path, change, reason):
    table = ray_table(model=CAM, R=np.eye(3)[None], t=np.zeros((1, 3)))
    change(table)
    with pytest.raises(RayTableError) as e:
        load_ray_table(_npz(tmp_path / "r.npz", **table))
    assert reason in _one_line(e)


def test_a_complete_npz_still_loads(tmp_path):
    table = ray_table(model=CAM, R=np.eye(3)[None], t=np.zeros((1, 3)), dense=True)
    back = load_ray_table(_npz(tmp_path / "r.npz", **table))
    np.testing.assert_allclose(back["directions"], table["directions"])


@pytest.mark.parametrize("old,new,reason", [
    ("data: [ 10., 0., 5.5, 0., 10., 4., 0., 0., 1. ]", "data: [ 10., 0., 5.5 ]",
     "camera_matrix is 3x3 but has 3 data values"),
    ("dt: d", "dt: q", "dt 'q'"),
    ("data: [ 12, 9 ]", "data: [ 12.5, 9 ]", "non-integer"),
    ("rows: 3", "rows: three", "integer rows and cols"),
])
def test_malformed_yaml_matrix_is_a_model_file_error(tmp_path, old, new, reason):
    text = model_yaml(CAM)
    assert old in text
    (tmp_path / "m.yaml").write_text(text.replace(old, new, 1))
    with pytest.raises(ModelFileError) as e:
        load_model(tmp_path / "m.yaml")
    assert reason in _one_line(e)


def test_opencv_yaml_with_other_entries_still_loads(tmp_path):
    """What OpenCV's calibration sample writes beside the camera is skipped."""
    text = model_yaml(CAM) + ("calibration_time: \"Mon Jan  1 2024\"\nnr_of_frames: 12\n"
                              "flags: 0\nper_view_reprojection_errors: !!opencv-matrix\n"
                              "   rows: 2\n   cols: 1\n   dt: f\n   data: [ 0.2,\n      0.3 ]\n"
                              "image_points: !!opencv-nd-matrix\n   sizes: [ 2, 1 ]\n"
                              "   dt: \"2f\"\n   data: [ 1., 2., 3., 4. ]\n")
    (tmp_path / "m.yaml").write_text(text)
    m = load_model(tmp_path / "m.yaml")
    assert m.image_size == (12, 9) and abs(m.fx - 10.0) < 1e-12


@pytest.mark.parametrize("spec,reason", [
    ("chessboard:100000x100000:1", "at most 100000 points"),
    ("circles:2000x2000:1", "at most 100000 points"),
    ("chessboard:8x6:1e308", "too large"),
    ("chessboard:300x300:1e7", "too large"),
])
def test_absurd_targets_are_refused_before_allocating(spec, reason):
    t0 = time.perf_counter()
    with pytest.raises(TargetError) as e:
        parse_target(spec)
    assert reason in _one_line(e)
    assert time.perf_counter() - t0 < 1.0
