"""Perspective views of a generic model: the part it does not image (no grid seen there)
is hatched, not black, and the line under the view says the imaged fraction and why."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from core.calib.chain import calibrate_generic  # noqa: E402
from core.sim.scenes import dense_scene  # noqa: E402
from core.synth import UNIMAGED_RGB  # noqa: E402


def test_the_uncalibrated_part_is_hatched_and_counted(qtbot, win, tmp_path):
    import cv2

    ms, _ = dense_scene("pinhole", K=6, seed=0)
    for k, im in enumerate(ms.images.values()):
        im.path = str(tmp_path / f"g{k}.png")
        cv2.imwrite(im.path, np.full((480, 640, 3), 200, np.uint8))
    win.state.set_matches(ms)
    win.state.set_calibration("generic-central", calibrate_generic(ms, "central"))
    win.state.choose("generic-central")
    page = win.page["perspective"]
    win.go_to("perspective")
    page.set_angles(fov=60, yaw=0, pitch=0, roll=0)
    qtbot.waitUntil(lambda: page.presenter.up_to_date() and "FOV 60°" in page.look.message, timeout=60_000)
    view = page.presenter.last_result[0]  # the image on show
    assert "of the view is imaged (hatched: not calibrated, no grid seen there)" in page.look.message
    frac = float(page.look.message.split("% of the view")[0].split("·")[-1])
    assert 1 <= frac < 99
    tones = {tuple(c) for c in view.reshape(-1, 3)}
    assert {tuple(t) for t in UNIMAGED_RGB} <= tones  # hatched ...
    assert (0, 0, 0) not in tones  # ... and nothing black (the source is a grey 200)
