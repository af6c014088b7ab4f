"""The part of a view a model does not image is hatched in two violet tones, never black."""
from __future__ import annotations

import numpy as np

from core.synth import UNIMAGED_RGB, mark_unimaged


def test_rgb_grey_and_uint16_views_are_hatched_where_not_imaged():
    valid = np.zeros((20, 30), bool)
    valid[5:15, 10:25] = True
    rgb = np.full((20, 30, 3), 7, np.uint8)
    out = mark_unimaged(rgb, valid)
    assert (out[valid] == 7).all() and (rgb == 7).all()  # imaged pixels kept; input untouched
    assert {tuple(c) for c in out[~valid]} == {tuple(t) for t in UNIMAGED_RGB}
    assert out[~valid].min() > 40  # not black
    grey = mark_unimaged(np.zeros((20, 30), np.uint8), valid)
    assert len(np.unique(grey[~valid])) == 2 and grey[~valid].min() > 40 and (grey[valid] == 0).all()
    deep = mark_unimaged(np.zeros((20, 30, 3), np.uint16), valid)
    assert deep[~valid].min() > 40 * 256
    assert mark_unimaged(rgb, np.ones((20, 30), bool)).tolist() == rgb.tolist()


def test_alpha_and_dtypes_opencv_lacks_are_hatched_too():
    valid = np.zeros((20, 30), bool)
    valid[5:15, 10:25] = True
    rgba = mark_unimaged(np.zeros((20, 30, 4), np.uint8), valid)
    assert (rgba[~valid, 3] == 255).all() and (rgba[valid] == 0).all()     # opaque alpha
    wide = mark_unimaged(np.zeros((20, 30, 3), np.int64), valid)            # no cv2 int64
    assert wide.dtype == np.int64 and (wide[valid] == 0).all()
    tones = {tuple(np.round(c / (np.iinfo(np.int64).max / 255.0))) for c in wide[~valid]}
    assert tones == {tuple(t) for t in UNIMAGED_RGB}      # the tones on the dtype's scale
