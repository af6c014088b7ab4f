"""core/io/ply.py: ASCII PLY round trip, refusals."""
import numpy as np
import pytest

from core.io.ply import PlyError, read_ply, write_ply


def test_round_trip_is_exact_with_and_without_colours(tmp_path):
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(50, 3)) * 1e3
    col = rng.integers(0, 256, size=(50, 3))
    write_ply(tmp_path / "a.ply", pts)
    back, c = read_ply(tmp_path / "a.ply")
    assert c is None and np.array_equal(back, pts)
    write_ply(tmp_path / "b.ply", pts, col)
    back, c = read_ply(tmp_path / "b.ply")
    assert np.array_equal(back, pts) and np.array_equal(c, col)
    text = (tmp_path / "b.ply").read_text()
    assert text.startswith("ply\nformat ascii 1.0\n") and "element vertex 50" in text


def test_empty_cloud_round_trips(tmp_path):
    write_ply(tmp_path / "e.ply", np.zeros((0, 3)))
    back, _ = read_ply(tmp_path / "e.ply")
    assert back.shape == (0, 3)


@pytest.mark.parametrize("pts,match", [(np.zeros((4, 2)), "must be"),
                                       (np.array([[0, 0, np.nan]]), "not finite")])
def test_bad_points_are_refused_and_nothing_is_written(tmp_path, pts, match):
    with pytest.raises(PlyError, match=match):
        write_ply(tmp_path / "x.ply", pts)
    assert not (tmp_path / "x.ply").exists()


def test_not_a_ply_is_refused(tmp_path):
    (tmp_path / "n.ply").write_text("hello\n")
    with pytest.raises(PlyError, match="not an ASCII PLY"):
        read_ply(tmp_path / "n.ply")
    (tmp_path / "t.ply").write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\n"
                                    "property double y\nproperty double z\nend_header\n1 2 3\n")
    with pytest.raises(PlyError, match="expected 2 vertices"):
        read_ply(tmp_path / "t.ply")
