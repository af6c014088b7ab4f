"""The textured plane a semi-real check films (core.sim.textured.textured_plane_view): a
real photo as the texture of the plane z = dist, imaged through a calibrated camera that
translates; under a pinhole without distortion a sideways translation δ shifts the
image by f δ / dist."""
import cv2
import numpy as np
import pytest

from core.models import PinholeModel
from core.sim.textured import SceneError, textured_plane_view


def test_a_sideways_translation_shifts_a_pinhole_view_of_the_plane():
    rng = np.random.default_rng(3)
    tex = cv2.GaussianBlur(rng.uniform(0, 255, (600, 800)).astype(np.float32), (0, 0), 2.0)
    tex = cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    cam = PinholeModel(fx=150.0, fy=150.0, cx=79.5, cy=59.5, image_size=(160, 120))
    a = textured_plane_view(cam, tex, 2.0, 0.005, np.zeros(3))
    d = 3 * 2.0 / 150                                    # a 3 px shift
    b = textured_plane_view(cam, tex, 2.0, 0.005, np.array([d, 0.0, 0.0])).astype(float)
    c = textured_plane_view(cam, tex, 2.0, 0.005, np.array([0.0, -d, 0.0])).astype(float)
    a = a.astype(float)
    assert np.abs(b[:, :-3] - a[:, 3:]).max() <= 1.0      # the scene moves left by 3 px: rounding only
    assert np.abs(c[3:] - a[:-3]).max() <= 1.0            # and down by 3 px
    assert np.abs(b - a).mean() > 10 * np.abs(b[:, :-3] - a[:, 3:]).mean()
    far = textured_plane_view(cam, tex, 2.0, 0.0005, np.zeros(3))     # a small texture: black around it
    assert far[0, 0] == 0 and far[60, 80] > 0 and a.std() > 10
    with pytest.raises(SceneError, match="across the plane"):
        textured_plane_view(cam, tex, 2.0, 0.005, np.array([0.0, 0.0, 2.5]))
