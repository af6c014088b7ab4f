"""core.sfm.evaluate: the spec §7.5 metrics on sets with exactly known values."""
import numpy as np
import pytest

from core.sfm import SfmError, normalize, orthogonality, planarity, relative_distance_error
from core.sfm.evaluate import relative_distance_errors, scene_size

SQUARE = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])


def test_normalize_centres_and_scales_to_unit_sum_of_squares():
    P = normalize(SQUARE * 7 + [3, -2, 5])
    np.testing.assert_allclose(P.mean(0), 0, atol=1e-15)
    assert np.isclose(np.sum(P ** 2), 1.0)
    np.testing.assert_allclose(P, normalize(SQUARE))


def test_relative_distance_error_is_scale_free_and_exact():
    assert relative_distance_error(SQUARE * 3.0 + 1.0, SQUARE) == pytest.approx(0.0, abs=1e-12)
    stretched = SQUARE * [1.1, 1.0, 1.0]                # x stretched by 10 %
    errs = relative_distance_errors(stretched, SQUARE)
    # pairs: 2 along x, 2 along y, 2 diagonals; after normalisation
    s = np.sqrt(np.sum((SQUARE - SQUARE.mean(0)) ** 2)) / np.sqrt(
        np.sum((stretched - stretched.mean(0)) ** 2))
    expected = np.abs(np.array([1.1, np.hypot(1.1, 1), 1, 1, np.hypot(1.1, 1), 1.1]) * s
                      / np.array([1, np.sqrt(2), 1, 1, np.sqrt(2), 1]) - 1)
    np.testing.assert_allclose(errs, expected)
    assert relative_distance_error(stretched, SQUARE) == pytest.approx(100 * expected.mean())


def test_planarity_in_percent_of_the_scene_size():
    P = np.vstack([SQUARE, [[0.5, 0.5, 0.0]]])
    assert planarity(P) == pytest.approx(0.0, abs=1e-12)
    bumpy = SQUARE + np.array([[0, 0, 0.1], [0, 0, -0.1], [0, 0, 0.1], [0, 0, -0.1]])
    # the best plane is z = 0; every point is 0.1 from it; size = the largest distance
    size = scene_size(bumpy)
    assert planarity(bumpy) == pytest.approx(100 * 0.1 / size)
    assert planarity(bumpy, size=10.0) == pytest.approx(1.0)


def test_orthogonality_in_degrees():
    a = np.radians(80.0)
    wall = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])                # z = 0
    tilted = np.array([[0.0, 0, 0], [0, 1, 0], [np.cos(a), 0, np.sin(a)],
                       [np.cos(a), 1, np.sin(a)]])                              # 80° to it
    side = np.array([[0.0, 0, 0], [0, 1, 0], [0, 0, 1], [0, 1, 1]])               # x = 0
    P = np.vstack([wall, tilted, side])
    labels = np.repeat([0, 1, 2], 4)
    assert orthogonality(P, labels, [(0, 2)]) == pytest.approx(0.0, abs=1e-9)
    assert orthogonality(P, labels, [(0, 1)]) == pytest.approx(10.0)
    assert orthogonality(P, labels, [(0, 1), (0, 2)]) == pytest.approx(5.0)


def test_bad_input_is_one_clear_error():
    with pytest.raises(SfmError, match="differ in shape"):
        relative_distance_error(SQUARE, SQUARE[:3])
    with pytest.raises(SfmError, match="collinear"):
        planarity(np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]]))
    with pytest.raises(SfmError, match=r"\(N, 3\)"):
        normalize(np.zeros((4, 2)))
    with pytest.raises(SfmError, match="coincide"):
        normalize(np.ones((3, 3)))
    with pytest.raises(SfmError, match="no plane pairs"):
        orthogonality(SQUARE, np.zeros(4, int), [])
