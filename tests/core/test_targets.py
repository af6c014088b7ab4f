"""Target specs: parsing, point layouts, ids, and one-line errors for bad specs."""
import numpy as np
import pytest

from core.targets import (Charuco, Chessboard, CircleGrid, PointTarget, TargetError,
                          parse_target)


@pytest.mark.parametrize("spec, cls, n, unit, step", [
    ("chessboard:9x6:25mm", Chessboard, 54, "mm", 25.0),
    ("chessboard:8x5:0.03m", Chessboard, 40, "m", 0.03),
    ("chessboard:7x6:1", Chessboard, 42, "", 1.0),
    ("charuco:8x11:30mm:22mm:DICT_5X5_100", Charuco, 70, "mm", 30.0),
    ("charuco:5x7:4cm:3cm:DICT_4X4_50:legacy", Charuco, 24, "cm", 4.0),
    ("circles:4x11:20mm", CircleGrid, 44, "mm", 20.0),
    ("acircles:4x11:20mm", CircleGrid, 44, "mm", 20.0),
])
def test_parse_layouts(spec, cls, n, unit, step):
    t = parse_target(spec)
    assert isinstance(t, cls) and len(t) == n and t.unit == unit
    assert t.points.shape == (n, 3) and t.points.dtype == np.float64
    np.testing.assert_array_equal(t.ids, np.arange(n))
    assert (t.points[:, 2] == 0).all() and t.planar
    d = np.linalg.norm(t.points[1] - t.points[0])
    assert d == pytest.approx(step * (2 if spec.startswith("acircles") else 1))
    assert parse_target(t.spec).spec == t.spec            # the spec rebuilds the target
    np.testing.assert_array_equal(parse_target(t.spec).points, t.points)


def test_chessboard_order_rows_then_columns():
    t = parse_target("chessboard:4x3:10mm")
    np.testing.assert_array_equal(t.points[[0, 3, 4, 11], :2], [[0, 0], [30, 0], [0, 10], [30, 20]])


def test_asymmetric_grid_follows_opencv_layout():
    t = parse_target("acircles:4x11:1")
    # row i, column j at ((2j + i % 2), i) spacing units, as in OpenCV's calibration sample
    np.testing.assert_array_equal(t.points[4:8, :2], [[1, 1], [3, 1], [5, 1], [7, 1]])


def test_charuco_points_are_opencv_corners():
    t = parse_target("charuco:8x11:30mm:22mm:DICT_5X5_100")
    np.testing.assert_allclose(t.points, np.asarray(t.board().getChessboardCorners()))
    assert t.points[0, :2].tolist() == [30.0, 30.0]


@pytest.mark.parametrize("spec, message", [
    ("", "empty target spec"),
    ("checkerboard:9x6:25mm", "unknown target kind 'checkerboard'"),
    ("chessboard:9x6", "expected chessboard:CxR:SIZE"),
    ("chessboard:9by6:25mm", "bad grid size '9by6'"),
    ("chessboard:1x6:25mm", "at least 2x2"),
    ("chessboard:9x6:-3mm", "bad square size"),
    ("chessboard:9x6:0mm", "must be a positive number"),
    ("chessboard:9x6:25furlongs", "unknown unit 'furlongs'"),
    ("charuco:8x11:30mm:22mm", "expected charuco:"),
    ("charuco:8x11:30mm:32mm:DICT_5X5_100", "must be smaller than the square size"),
    ("charuco:8x11:30mm:22mm:DICT_9X9_1", "unknown ArUco dictionary"),
    ("charuco:20x20:30mm:22mm:DICT_4X4_50", "needs 200 markers"),
    ("charuco:8x11:30mm:22cm:DICT_5X5_100", "different units"),
    ("circles:4x11", "expected circles:CxR:SPACING"),
    ("points:", "expected points:FILE.csv"),
    ("points:/nonexistent/t.csv", "cannot read target file"),
])
def test_bad_specs_give_one_line_reasons(spec, message):
    with pytest.raises(TargetError, match=message) as e:
        parse_target(spec)
    assert "\n" not in str(e.value)


def test_point_target_from_point_file(tmp_path):
    f = tmp_path / "rig.csv"
    f.write_text("point_id,X,Y,Z\n3,0,0,0\n5,100,0,0\n9,0,0,100\n")  # two planes meet
    t = parse_target(f"points:{f}:mm")
    assert isinstance(t, PointTarget) and t.unit == "mm" and not t.planar
    np.testing.assert_array_equal(t.ids, [3, 5, 9])
    np.testing.assert_array_equal(t.points_of([9, 3]), [[0, 0, 100], [0, 0, 0]])
    with pytest.raises(KeyError, match="no point id 4"):
        t.points_of([4])


def test_point_target_from_correspondences(tmp_path):
    f = tmp_path / "obs.csv"
    f.write_text("image,u,v,X,Y,Z\na,1,2,0,0,0\na,3,4,0,1,0\nb,5,6,0,1,0\nb,7,8,0,0,5\n")
    t = parse_target(f"points:{f}")
    np.testing.assert_array_equal(t.ids, [0, 1, 2])
    np.testing.assert_array_equal(t.points, [[0, 0, 0], [0, 1, 0], [0, 0, 5]])


@pytest.mark.parametrize("text, message", [
    ("id,X,Y,Z\n1,0,0,0\n", "line 1: a target file needs the columns"),
    ("point_id,X,Y,Z\n1,0,0\n", "line 2: expected 4 columns"),
    ("point_id,X,Y,Z\n1,0,a,0\n", "line 2: point_id must be an integer"),
    ("point_id,X,Y,Z\n1,0,nan,0\n", "line 2: coordinates must be finite"),
    ("point_id,X,Y,Z\n1,0,0,0\n1,1,0,0\n", "ids must be unique"),
])
def test_bad_point_files(tmp_path, text, message):
    f = tmp_path / "t.csv"
    f.write_text(text)
    with pytest.raises(TargetError, match=message):
        parse_target(f"points:{f}")
