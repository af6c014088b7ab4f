"""``raycal detect`` and ``raycal import-matches``: sessions, summaries, exit codes."""
import cv2
import numpy as np
import pytest

from app.cli import main
from core.io.session import load_session
from core.models import PinholeModel
from core.sim.render import direction, facing_pose, render_board
from core.targets import parse_target

BOARD = parse_target("chessboard:9x6:25mm")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("shots")
    cam = PinholeModel(fx=500, fy=500, cx=319.5, cy=239.5, image_size=(640, 480))
    for k, tilt in enumerate([(10, 0, 0), (-15, 20, 10)]):
        img, _, _ = render_board(cam, *facing_pose(BOARD, direction(0, 0), 450, tilt), BOARD)
        cv2.imwrite(str(d / f"shot{k}.png"), img)
    (d / "notes.txt").write_text("not an image, and not picked up from a folder")
    (d / "text.png").write_text("not an image either")
    (d / "empty.jpg").write_bytes(b"")
    cv2.imwrite(str(d / "tiny.png"), np.zeros((1, 1), np.uint8))
    return d


def test_detect_folder_writes_session_and_summary(folder, tmp_path, capsys):
    out = tmp_path / "s.raycal"
    rc = main(["detect", str(folder), "--target", BOARD.spec, "-o", str(out), "--workers", "2"])
    cap = capsys.readouterr()
    assert rc == 0
    assert "5 images" in cap.out and "2 ok" in cap.out and "2 unreadable" in cap.out
    assert "1 too small" in cap.out and "text.png: unreadable" in cap.out
    assert "5/5" in cap.err                                     # the progress bar
    ms = load_session(out).matches
    assert ms.target == BOARD.spec and len(ms) == 5 and ms.image_size == (640, 480)
    assert len(ms.accepted()) == 2 and ms.n_observations() == 108
    assert ms["shot0.png"].quality["method"] == "classic"


def test_detect_none_found_exits_2(folder, tmp_path, capsys):
    rc = main(["detect", str(folder / "text.png"), str(folder / "empty.jpg"),
               "--target", BOARD.spec, "-o", str(tmp_path / "s.raycal")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and "found in none of the 2 images (2 unreadable)" in err[-1]
    assert not (tmp_path / "s.raycal").exists()


def test_wrong_board_size_exits_2(folder, tmp_path, capsys):
    rc = main(["detect", str(folder / "shot0.png"), "--target", "chessboard:7x5:25mm",
               "--no-fallbacks", "-o", str(tmp_path / "s.raycal")])
    out = capsys.readouterr()
    assert rc == 2 and "no target (no 7x5 chessboard found)" in out.out


@pytest.mark.parametrize("argv, message", [
    (["detect", "{empty}", "--target", "chessboard:9x6:25mm", "-o", "x.raycal"],
     "holds no images"),
    (["detect", "{folder}/nope.png", "--target", "chessboard:9x6:25mm", "-o", "x.raycal"],
     "no such file or folder"),
    (["detect", "{folder}", "--target", "chessboard:9x6", "-o", "x.raycal"],
     "expected chessboard:CxR:SIZE"),
    (["detect", "{folder}", "--target", "chessboard:9x6:1", "--workers", "0", "-o", "x"],
     "--workers must be at least 1"),
])
def test_user_errors_are_one_line(folder, tmp_path, capsys, argv, message):
    (tmp_path / "empty").mkdir()
    argv = [a.format(folder=folder, empty=tmp_path / "empty") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "Traceback" not in err[0]


def test_import_matches(tmp_path, capsys):
    f = tmp_path / "m.csv"
    f.write_text("image,u,v,X,Y,Z,point_id\na,1.5,2.25,0,0,0,0\na,3,4,10,0,0,1\n"
                 "b,5,6,10,0,0,1\n")
    rc = main(["import-matches", str(f), "-o", str(tmp_path / "m.raycal")])
    assert rc == 0 and "2 images, 3 observations" in capsys.readouterr().out
    ms = load_session(tmp_path / "m.raycal").matches
    np.testing.assert_array_equal(ms["a"].pixels, [[1.5, 2.25], [3, 4]])


def test_import_matches_bad_csv_names_the_line(tmp_path, capsys):
    f = tmp_path / "m.csv"
    f.write_text("image,u,v,X,Y,Z\na,1,2,3,4,5\na,1,2,3,4,5\n")
    assert main(["import-matches", str(f), "-o", str(tmp_path / "m.raycal")]) == 2
    err = capsys.readouterr().err
    assert "m.csv line 3: exact duplicate of line 2" in err
