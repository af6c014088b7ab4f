"""core/features.py: the one SIFT + ratio test + mutual check of the project."""
import threading

import cv2
import numpy as np
import pytest

from core.errors import RaycalError
from core.features import FeatureError, sift_matches
from core.jobs import Cancelled


def textured(seed, shape=(340, 440)):
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.normal(size=shape), (0, 0), 2.0)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def test_matches_follow_a_known_shift_and_are_mutual_ratio_tested():
    big = textured(5)
    a, b = big[:300, :400], big[4:304, 7:407]          # b's pixel (u, v) = a's (u + 7, v + 4)
    src, dst, conf = sift_matches(a, b, ratio=0.75)
    assert src.shape == dst.shape == (len(conf), 2) and len(conf) > 200
    err = np.linalg.norm(src - dst - (7.0, 4.0), axis=1)
    assert np.median(err) < 0.05 and np.mean(err < 1.0) > 0.98
    assert np.all((conf > 0.25 - 1e-9) & (conf <= 1))
    strict = sift_matches(a, b, ratio=0.5)[2]
    assert len(strict) < len(conf) and strict.min() >= 0.5 - 1e-9


def test_bad_input_and_cancel():
    flat = np.full((120, 160), 90, np.uint8)
    with pytest.raises(FeatureError, match="too few SIFT features"):
        sift_matches(flat, flat)
    with pytest.raises(FeatureError, match="ratio"):
        sift_matches(textured(1), textured(1), ratio=1.2)
    assert issubclass(FeatureError, RaycalError)
    stop = threading.Event()
    stop.set()
    with pytest.raises(Cancelled):
        sift_matches(textured(1)[:200, :200], textured(2)[:200, :200], cancel=stop)
