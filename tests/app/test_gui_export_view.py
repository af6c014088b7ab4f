"""Export page: undistorted images can look the way the Perspective views step looks (its
yaw, pitch, roll and FOV), their part not imaged is hatched and its fraction logged, and a
model file that cannot be made says so in plain words."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.steps.export.presenter import run_export  # noqa: E402
from core.calib.compare import calibrate  # noqa: E402
from core.synth import UNIMAGED_RGB, PinholeView, perspective_map, undistort_image  # noqa: E402


def test_the_export_takes_the_perspective_views_orientation(qtbot, win, sim_matches, tmp_path):
    ms, _ = sim_matches
    ms = ms.copy()
    img = np.zeros((480, 640, 3), np.uint8)
    img[..., 0] = np.arange(640)[None, :] * 255 // 640
    img[..., 1] = np.arange(480)[:, None] * 255 // 480
    for k, im in enumerate(ms.images.values()):
        im.path = str(tmp_path / f"v{k}.png")
        cv2.imwrite(im.path, img[..., ::-1])
    win.state.set_matches(ms)
    win.state.set_calibration("pinhole", calibrate(ms, "pinhole"))
    win.state.choose("pinhole")
    export = win.page["export"]
    win.go_to("export")
    assert not export.use_view.isChecked() and export.options()["yaw"] == 0.0  # by default
    win.go_to("perspective")
    win.page["perspective"].set_angles(fov=60, yaw=30, pitch=-10, roll=5)
    qtbot.waitUntil(lambda: win.state.settings.get("perspective", {}).get("roll") == 5.0, timeout=5000)
    win.go_to("export")
    assert export.use_view.isEnabled() and not export.use_view.isChecked()
    export.use_view.setChecked(True)
    assert "yaw 30°" in export.view_note.text()
    o = export.options()
    assert (o["yaw"], o["pitch"], o["roll"], o["fov"]) == (30.0, -10.0, 5.0, 60.0)
    o.update(folder=str(tmp_path / "out"), rays=False, model_formats=[], images=[ms.ids()[0]],
             size=[160, 120], undistort=True)
    log = run_export(win.state.calibrations["pinhole"], ms, lambda p: img, o)
    assert log[0].startswith("wrote")
    got = cv2.imread(str(tmp_path / "out" / "undistorted" / f"{ms.ids()[0]}.png"))[..., ::-1]
    cal = win.state.calibrations["pinhole"]
    view = PinholeView.make((160, 120), fov=60, yaw=30, pitch=-10, roll=5)
    want = undistort_image(cal.model, img, view)
    straight = undistort_image(cal.model, img, PinholeView.make((160, 120), fov=60))
    ok = perspective_map(cal.model, view).valid
    assert 0.3 < ok.mean() < 1.0  # looking 30° right: part of the view is off the image
    assert np.abs(got[ok].astype(int) - want[ok].astype(int)).mean() < 1.0
    assert np.abs(got[ok].astype(int) - straight[ok].astype(int)).mean() > 10.0
    # the part not imaged is hatched in the two tones, not black, and the log says how much
    tones = {tuple(c) for c in got[~ok].reshape(-1, 3)}
    assert tones == {tuple(t) for t in UNIMAGED_RGB}
    assert f"({ok.mean():.0%} of the view imaged; the rest hatched)" in log[0]


def test_colmap_refusal_reads_well(tmp_path):
    from core.io.model_io import ModelFileError, save_model
    from core.models import GenericModel

    m = GenericModel(pixels=np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
                     origins=np.zeros((3, 3)), directions=np.tile([0.0, 0.0, 1.0], (3, 1)),
                     image_size=(2, 2), kind="central", center=np.zeros(3))
    with pytest.raises(ModelFileError) as e:
        save_model(tmp_path / "cameras.txt", m)
    assert "has no COLMAP camera form" in str(e.value) and "no a " not in str(e.value)
