"""Review's quick undistorted preview (issue #14, new views): the image on show through
the model in use, rendered in the background as the perspective step would, following
image changes; a model with no single viewpoint says why there is none."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.steps.perspective.presenter import ViewRequest, render  # noqa: E402
from app.steps.review.presenter import PREVIEW_FOV, PREVIEW_SIZE  # noqa: E402
from core.calib.parametric import calibrate_parametric  # noqa: E402


@pytest.fixture
def review(win, sim_matches, tmp_path):
    ms, _cam = sim_matches
    ms = ms.copy()
    rng = np.random.default_rng(0)
    for k, im in enumerate(ms.images.values()):
        img = cv2.resize(rng.integers(0, 255, (24, 32, 3), dtype=np.uint8), (640, 480),
                         interpolation=cv2.INTER_NEAREST)
        im.path = str(tmp_path / f"img{k}.png")
        cv2.imwrite(im.path, img)
    win.state.set_matches(ms)
    win.state.set_calibration("pinhole", calibrate_parametric(ms, "pinhole"))
    win.go_to("review")
    return win.page["review"]


def test_preview_is_the_model_in_use_view_and_follows_the_image(review, win, qtbot):
    p = review.presenter
    ids = win.state.matches.ids()
    review.show_image(ids[1])
    with qtbot.waitSignal(p.preview_ready, timeout=30_000) as sig:
        review.undistort.setChecked(True)
    assert sig.args[0] == ids[1]
    img = review.cache.get(win.state.matches[ids[1]].path)
    model = win.state.chosen_calibration()[1].model
    want = render(ViewRequest(model, img, PREVIEW_FOV, 0.0, 0.0, 0.0, PREVIEW_SIZE, None))[0]
    assert sig.args[1].shape == (PREVIEW_SIZE[1], PREVIEW_SIZE[0], 3)
    assert np.array_equal(sig.args[1], want)
    qtbot.waitUntil(lambda: review.preview.pixmap() is not None and not review.preview.pixmap().isNull(),
                    timeout=5_000)
    with qtbot.waitSignal(p.preview_ready, timeout=30_000) as sig:
        review.show_image(ids[3])
    assert sig.args[0] == ids[3]
    review.undistort.setChecked(False)
    assert review.preview.isHidden()


def test_no_preview_without_a_central_model(review, win, qtbot):
    win.state.choose(None)
    review.undistort.setChecked(True)
    assert "calibrate one first" in review.preview.text()
