"""Pair files ``u1,v1,u2,v2[,plane]``: a round trip keeps the pixels to 1e-4 px and the
planes; each bad file is refused with a one-line PairFileError (what the command prints)."""
from __future__ import annotations

import numpy as np
import pytest

from core.epipolar.pairfile import PairFileError, read_pairs, write_pairs
from core.errors import RaycalError


def test_round_trip_keeps_pixels_and_planes(tmp_path):
    rng = np.random.default_rng(3)
    pairs = rng.uniform(-50.0, 1300.0, (40, 4))
    planes = rng.integers(-1, 3, 40)
    path = tmp_path / "pairs.csv"
    write_pairs(path, pairs, planes)
    back, back_planes = read_pairs(path)
    assert back.shape == (40, 4)
    np.testing.assert_allclose(back, pairs, atol=5e-5)
    np.testing.assert_array_equal(back_planes, planes)
    assert path.read_text().splitlines()[0] == "u1,v1,u2,v2,plane"
    assert [p.name for p in tmp_path.iterdir()] == ["pairs.csv"]  # no temporary file left


def test_without_planes_every_label_is_minus_one(tmp_path):
    path = tmp_path / "p.csv"
    write_pairs(path, np.arange(8.0).reshape(2, 4))
    assert read_pairs(path)[1].tolist() == [-1, -1]
    path.write_text(" u2 ,u1,extra,v2,v1,plane\n3,1,x,4,2,\n7,5,y,8,6,2\n")
    pairs, planes = read_pairs(path)  # column order, spaces and extra columns do not matter
    np.testing.assert_array_equal(pairs, [[1, 2, 3, 4], [5, 6, 7, 8]])
    assert planes.tolist() == [-1, 2]


def test_an_empty_table_reads_as_no_pairs(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("u1,v1,u2,v2\n")
    pairs, planes = read_pairs(path)
    assert pairs.shape == (0, 4) and planes.shape == (0,)


@pytest.mark.parametrize("text, message", [
    ("a,b\n1,2\n", "header must contain u1,v1,u2,v2 (missing u1,v1,u2,v2)"),
    ("u1,v1,u2\n1,2,3\n", "header must contain u1,v1,u2,v2 (missing v2)"),
    ("", "header must contain u1,v1,u2,v2 (missing u1,v1,u2,v2)"),
    ("u1,v1,u2,v2\n1,2,3,4\n1,2,three,4\n", "line 3: u1,v1,u2,v2 must be numbers"),
    ("u1,v1,u2,v2\n1,2,3\n", "line 2: u1,v1,u2,v2 must be numbers"),
    ("u1,v1,u2,v2\n1,2,nan,4\n", "pixels must be finite numbers"),
    ("u1,v1,u2,v2,plane\n1,2,3,4,top\n", "line 2: plane must be an integer"),
])
def test_bad_files_are_refused_with_a_one_line_reason(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(PairFileError) as e:
        read_pairs(path)
    assert str(e.value) == f"{path}: {message}"
    assert isinstance(e.value, RaycalError)


def test_missing_unreadable_and_unwritable_files(tmp_path):
    with pytest.raises(PairFileError, match=r"^no such file: .*none\.csv$"):
        read_pairs(tmp_path / "none.csv")
    binary = tmp_path / "binary.csv"
    binary.write_bytes(b"u1,v1,u2,v2\n\xff\xfe\x00\n")
    with pytest.raises(PairFileError, match="^cannot read "):
        read_pairs(binary)
    with pytest.raises(PairFileError, match="^no such file"):
        read_pairs(tmp_path)  # a folder
    with pytest.raises(PairFileError, match="^cannot write .*does not exist"):
        write_pairs(tmp_path / "no" / "p.csv", np.zeros((1, 4)))
    with pytest.raises(PairFileError, match="2 pairs but 3 plane labels"):
        write_pairs(tmp_path / "p.csv", np.zeros((2, 4)), [0, 1, 2])
