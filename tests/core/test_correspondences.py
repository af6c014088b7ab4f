"""Correspondences CSV: exact round trips, kept multi-pixel observations, line-named errors."""
import numpy as np
import pytest

from core.io.correspondences import (CorrespondenceError, read_correspondences,
                                     write_correspondences)
from core.io.session import Session, load_session, save_session
from core.matches import FLAG_REFINE_MOVED, REJECTED, ImageMatches, MatchSet

HEADER = "image,u,v,X,Y,Z,point_id\n"


def random_set(seed=0) -> MatchSet:
    rng = np.random.default_rng(seed)
    ms = MatchSet()
    for k in range(4):
        n = 30
        ids = rng.integers(0, 20, n)                 # repeated ids within an image
        pts = np.stack([ids * 0.1 + 1 / 3, ids * np.pi, np.zeros(n) - 1e-300], axis=1)
        ms.add_image(ImageMatches.new(f"cam{k},frame \"{k}\"", rng.uniform(-1, 5000, (n, 2)) / 7,
                                      ids, pts, detection="ok"))
    return ms


def test_round_trip_is_exact(tmp_path):
    ms = random_set()
    f = tmp_path / "m.csv"
    write_correspondences(f, ms)
    back = read_correspondences(f)
    assert back.ids() == ms.ids()
    for a, b in zip(ms.images.values(), back.images.values()):
        assert a.pixels.tobytes() == b.pixels.tobytes()
        assert a.points.tobytes() == b.points.tobytes()
        np.testing.assert_array_equal(a.point_ids, b.point_ids)
    (tmp_path / "again").mkdir()
    g = tmp_path / "again" / "m.csv"
    write_correspondences(g, back)
    assert g.read_text() == f.read_text()
    assert read_correspondences(g).same_as(back)


def test_same_target_point_at_several_pixels_is_kept(tmp_path):
    f = tmp_path / "mirror.csv"
    f.write_text("image,u,v,X,Y,Z\n"
                 "a,10,20,0,0,0\n"
                 "a,300,400,0,0,0\n"        # the same point seen through a mirror
                 "a,11,20,1,0,0\n"
                 "b,5,5,1,0,0\n")
    ms = read_correspondences(f)
    assert ms.ids() == ["a", "b"]
    np.testing.assert_array_equal(ms["a"].point_ids, [0, 0, 1])
    np.testing.assert_array_equal(ms["b"].point_ids, [1])
    np.testing.assert_array_equal(ms["a"].pixels, [[10, 20], [300, 400], [11, 20]])


def test_export_leaves_out_rejected_unless_asked(tmp_path):
    ms = random_set()
    ms["cam0,frame \"0\""].status = REJECTED
    im = ms["cam1,frame \"1\""]
    im.point_status[:5] = REJECTED
    write_correspondences(tmp_path / "a.csv", ms)
    back = read_correspondences(tmp_path / "a.csv")
    assert len(back) == 3 and len(back["cam1,frame \"1\""]) == 25
    write_correspondences(tmp_path / "b.csv", ms, active_only=False)
    assert sum(len(i) for i in read_correspondences(tmp_path / "b.csv").images.values()) == 120


@pytest.mark.parametrize("text, message", [
    ("", "file is empty"),
    ("image,u,v,X,Y\na,1,2,3,4\n", "line 1: missing column.*Z"),
    ("image,u,v,X,Y,Z\n", "no correspondences"),
    ("image,u,u,X,Y,Z\n", "line 1: column 'u' appears twice"),
    ("image,u,v,X,Y,Z\na,1,2,3,4,5\na,1,2,3\n", "line 3: expected 6 columns, got 4"),
    ("image,u,v,X,Y,Z\na,1,2,3,4,5\na,1,two,3,4,5\n", "line 3: v = 'two' is not a number"),
    ("image,u,v,X,Y,Z\na,1,nan,3,4,5\n", "line 2: v = nan is not finite"),
    ("image,u,v,X,Y,Z\na,1,2,inf,4,5\n", "line 2: X = inf is not finite"),
    ("image,u,v,X,Y,Z\na,1,2,3,4,5\nb,1,2,3,4,5\na,1,2,3,4,5\n", "line 4: exact duplicate of line 2"),
    ("image,u,v,X,Y,Z\n,1,2,3,4,5\n", "line 2: empty image identifier"),
    (HEADER + "a,1,2,3,4,5,x\n", "line 2: point_id = 'x' is not an integer"),
    (HEADER + "a,1,2,3,4,5,7\na,8,9,3,4,6,7\n", "line 3: point_id 7 has coordinates"),
])
def test_malformed_rows_name_the_line(tmp_path, text, message):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(CorrespondenceError, match=message):
        read_correspondences(f)


def test_blank_lines_and_extra_columns_are_tolerated(tmp_path):
    f = tmp_path / "ok.csv"
    f.write_text("note,image,u,v,X,Y,Z\n\nx,a,1,2,3,4,5\n\ny,a,1.5,2,3,4,6\n")
    ms = read_correspondences(f)
    np.testing.assert_array_equal(ms["a"].point_ids, [0, 1])


def test_missing_file():
    with pytest.raises(CorrespondenceError, match="file not found"):
        read_correspondences("/nonexistent/x.csv")


def test_session_keeps_point_flags_and_quality(tmp_path):
    ms = random_set()
    im = ms["cam2,frame \"2\""]
    im.point_flags[3] = FLAG_REFINE_MOVED
    im.quality.update({"coverage": 0.25, "method": "sb", "refine_rms_px": float("nan")})
    save_session(tmp_path / "s.raycal", Session(matches=ms))
    back = load_session(tmp_path / "s.raycal").matches
    assert back.same_as(ms)
