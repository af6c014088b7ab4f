"""Edit commands: each applies the intended change and reverts bit for bit."""
import numpy as np
import pytest

from core.edits import (AddPoint, Batch, DeletePoint, EditError, MovePoint, RedetectImage,
                        RejectImage, RejectPoint, RestoreImage, RestorePoint)
from core.matches import AUTO, EDITED, FLAG_REFINE_MOVED, REJECTED, ImageMatches, MatchSet
from core.targets import parse_target

BOARD = parse_target("chessboard:4x3:10mm")


def make_set() -> MatchSet:
    rng = np.random.default_rng(3)
    ms = MatchSet(target=BOARD.spec, image_size=(640, 480))
    for k in range(3):
        n = len(BOARD)
        ms.add_image(ImageMatches.new(
            f"img{k}", rng.uniform(0, 600, (n, 2)), BOARD.ids, BOARD.points,
            point_flags=np.where(np.arange(n) == 2, FLAG_REFINE_MOVED, 0),
            quality={"coverage": 0.1 * k, "method": "sb"}, path=f"/x/img{k}.png"))
    return ms


COMMANDS = [
    MovePoint("img1", 4, (10.25, 20.5)),
    DeletePoint("img0", 0),
    DeletePoint("img2", 11),
    AddPoint.of_target("img1", (33.3, 44.4), BOARD, 7),
    RejectPoint("img0", 5),
    RestorePoint("img0", 5),
    RejectImage("img2"),
    RestoreImage("img2"),
    RedetectImage("img1", ImageMatches.new("img1", np.zeros((0, 2)), [], np.zeros((0, 3)),
                                           status=REJECTED, detection="no target")),
    Batch([MovePoint("img0", 1, (1.0, 2.0)), DeletePoint("img0", 3), RejectImage("img1")]),
]


@pytest.mark.parametrize("cmd", COMMANDS, ids=lambda c: type(c).__name__)
def test_apply_changes_and_revert_restores_bit_for_bit(cmd):
    ms = make_set()
    before = ms.copy()
    cmd.apply(ms)
    assert not ms.same_as(before)
    assert cmd.text
    cmd.revert(ms)
    assert ms.same_as(before)
    cmd.apply(ms)                        # redo after undo gives the same state again
    once = ms.copy()
    cmd.revert(ms)
    cmd.apply(ms)
    assert ms.same_as(once)


def test_effects():
    ms = make_set()
    MovePoint("img1", 4, (10.25, 20.5)).apply(ms)
    assert tuple(ms["img1"].pixels[4]) == (10.25, 20.5) and ms["img1"].point_status[4] == EDITED
    AddPoint.of_target("img1", (1.5, 2.5), BOARD, 7).apply(ms)
    im = ms["img1"]
    assert len(im) == 13 and im.point_ids[-1] == 7 and im.point_status[-1] == EDITED
    np.testing.assert_array_equal(im.points[-1], BOARD.points[7])
    # the same target id twice in one image is allowed (mirror systems, rigs)
    assert np.count_nonzero(im.point_ids == 7) == 2
    DeletePoint("img0", 2).apply(ms)
    assert len(ms["img0"]) == 11 and 2 not in ms["img0"].point_ids
    assert not ms["img0"].point_flags.any()    # the flagged row went with its point
    RejectPoint("img2", 0).apply(ms)
    assert ms["img2"].point_status[0] == REJECTED and not ms["img2"].active_mask[0]
    RejectImage("img2").apply(ms)
    assert [im.image_id for im in ms.accepted()] == ["img0", "img1"]
    RestoreImage("img2").apply(ms)
    assert ms["img2"].status == EDITED


def test_edits_replace_arrays_instead_of_writing_into_them():
    ms = make_set()
    old_pixels, old_status = ms["img0"].pixels, ms["img0"].point_status
    saved = old_pixels.copy()
    MovePoint("img0", 0, (5.0, 5.0)).apply(ms)
    np.testing.assert_array_equal(old_pixels, saved)       # a snapshot's array is untouched
    assert (old_status == AUTO).all()
    assert tuple(ms["img0"].pixels[0]) == (5.0, 5.0)


@pytest.mark.parametrize("cmd, message", [
    (MovePoint("nope", 0, (1, 2)), "no image 'nope'"),
    (MovePoint("img0", 12, (1, 2)), "has no point 12"),
    (MovePoint("img0", 0, (np.nan, 2)), "finite"),
    (DeletePoint("img0", -1), "has no point -1"),
    (AddPoint("img0", (1, 2), 3, (0, 0)), "three finite numbers"),
    (RedetectImage("img0", ImageMatches.new("other", np.zeros((0, 2)), [], np.zeros((0, 3)))),
     "carries image id"),
    (Batch([MovePoint("img0", 0, (1, 2)), DeletePoint("img0", 99)]), "has no point 99"),
])
def test_invalid_edits_raise_and_leave_the_set_unchanged(cmd, message):
    ms = make_set()
    before = ms.copy()
    with pytest.raises(EditError, match=message):
        cmd.apply(ms)
    assert ms.same_as(before)


def test_add_point_unknown_target_id():
    with pytest.raises(EditError, match="no point id 99"):
        AddPoint.of_target("img0", (1, 2), BOARD, 99)


def test_undo_stack_sequence_returns_to_start():
    ms = make_set()
    start = ms.copy()
    stack = [MovePoint("img0", 3, (9.0, 9.0)), DeletePoint("img0", 3), AddPoint.of_target(
        "img0", (7.0, 7.0), BOARD, 3), RejectImage("img1"), MovePoint("img0", 11, (0.5, 0.5))]
    for c in stack:
        c.apply(ms)
    for c in reversed(stack):
        c.revert(ms)
    assert ms.same_as(start)
    assert ms["img0"].point_status.dtype == np.int8 and (ms["img0"].point_status == AUTO).all()

