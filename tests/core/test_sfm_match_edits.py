"""core/sfm/match_edits.py: edits are pure functions on PairMatches."""
import numpy as np
import pytest

from core.sfm.match_edits import (AUTO, MANUAL, OUTLIER, MatchEditError, PairMatches, add_match,
                                  delete_matches, move_match, set_status)


def three():
    return PairMatches.from_pixels((0, 1), [[1, 2], [3, 4], [5, 6]], [[7, 8], [9, 10], [11, 12]],
                                   status=[AUTO, OUTLIER, AUTO], residual=[0.1, 9.0, 0.2])


def test_add_move_delete_return_new_values_and_leave_the_input():
    m = three()
    a = add_match(m, (20, 21), (22, 23))
    assert len(a) == 4 and a.status[-1] == MANUAL and np.isnan(a.residual[-1])
    assert np.array_equal(a.pixels_b[-1], [22, 23]) and len(m) == 3
    mv = move_match(m, 0, 1, (70, 80))
    assert np.array_equal(mv.pixels_b[0], [70, 80]) and np.array_equal(mv.pixels_a[0], [1, 2])
    assert mv.status[0] == MANUAL and np.isnan(mv.residual[0])
    assert np.array_equal(m.pixels_b[0], [7, 8]) and m.status[0] == AUTO
    d = delete_matches(m, [2, 0, 2])
    assert len(d) == 1 and np.array_equal(d.pixels_a, [[3, 4]]) and d.status[0] == OUTLIER
    assert list(m.used()) == [True, False, True]
    assert m.counts() == {"auto": 2, "outlier": 1, "manual": 0}
    assert set_status(m, [1], MANUAL).used().all()


@pytest.mark.parametrize("edit,match", [
    (lambda m: move_match(m, 3, 0, (1, 1)), "no match 3"),
    (lambda m: move_match(m, 0, 2, (1, 1)), "side is 0"),
    (lambda m: add_match(m, (np.nan, 1), (1, 1)), "two finite numbers"),
    (lambda m: delete_matches(m, [-1]), "no match -1"),
    (lambda m: set_status(m, [0], 7), "unknown match status"),
])
def test_bad_edits_are_refused(edit, match):
    with pytest.raises(MatchEditError, match=match):
        edit(three())


def test_construction_checks_the_shapes_and_the_views():
    with pytest.raises(MatchEditError, match="2 pixels in view a but 1"):
        PairMatches.from_pixels((0, 1), [[1, 2], [3, 4]], [[1, 2]])
    with pytest.raises(MatchEditError, match="view 1 twice"):
        PairMatches.from_pixels((1, 1), [[1, 2]], [[1, 2]])
