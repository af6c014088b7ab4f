"""The export presenter without a window: it plans and writes the chosen model's files
into a folder in the background, and logs what it skipped."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.steps.export import ExportPresenter  # noqa: E402
from app.steps.export.presenter import frame_choices, plan_export  # noqa: E402
from core.calib.compare import calibrate  # noqa: E402


def options(folder, **kw) -> dict:
    d = {"folder": str(folder), "rays": True, "ray_formats": ["npz", "csv"], "frame": "grid:0",
         "dense": False, "step": 16, "model_formats": ["json", "yaml"], "undistort": False,
         "images": [], "fov": 100.0, "size": [320, 240]}
    d.update(kw)
    return d


def test_the_plan_names_every_file_in_order():
    plan = plan_export(options("x", model_formats=["json", "colmap"], undistort=True,
                               images=["a.png", "b.png"]))
    assert plan == [("rays", "rays.npz", None), ("rays", "rays.csv", None),
                    ("model", "model.json", None), ("model", "cameras.txt", None),
                    ("image", "undistorted/a.png", "a.png"), ("image", "undistorted/b.png", "b.png")]


def test_export_writes_the_files_to_the_folder(qtbot, ctx, sim_matches, tmp_path):
    ms, _cam = sim_matches
    ctx.state.set_matches(ms)
    cal = calibrate(ms, "pinhole")
    ctx.state.set_calibration("pinhole", cal)
    p = ExportPresenter(ctx, lambda path: None)
    frames = [f for _label, f in frame_choices(cal)]
    assert frames == ["camera"] + [f"grid:{k}" for k in range(6)]  # its own frame first
    out = tmp_path / "out"
    with qtbot.waitSignal(p.control.finished, timeout=60_000):
        assert p.export(options(out)) is not None
    assert p.last_log == [f"wrote {out / n}" for n in ("rays.npz", "rays.csv", "model.json", "model.yaml")]
    assert p.badge() == "4 files" and ctx.messages[-1] == ("info", f"exported 4 files to {out}")
    z = np.load(out / "rays.npz")
    np.testing.assert_allclose(np.linalg.norm(z["directions"], axis=1), 1.0, atol=1e-9)
    assert json.loads((out / "model.json").read_text())["model"] == "pinhole"
    assert "camera_matrix" in (out / "model.yaml").read_text()
    assert ctx.state.settings["export"]["ray_formats"] == ["npz", "csv"]


def test_a_file_that_cannot_be_made_is_skipped_and_logged(qtbot, ctx, sim_matches, tmp_path):
    ms, _cam = sim_matches
    ctx.state.set_matches(ms)
    ctx.state.set_calibration("pinhole", calibrate(ms, "pinhole"))
    p = ExportPresenter(ctx, lambda path: None)  # no image can be read
    opts = options(tmp_path, rays=False, model_formats=["json"], undistort=True, images=["grid00"])
    with qtbot.waitSignal(p.control.finished, timeout=60_000):
        p.export(opts)
    assert p.last_log[0].startswith("wrote") and p.last_log[1].startswith("skipped undistorted/grid00.png")
    assert p.export(options("")) is None and ctx.messages[-1] == ("error", "choose an output folder first")
