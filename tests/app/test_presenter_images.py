"""The images presenter without a window: images are added from folders and files, the
target spec is checked by the core, detection runs in the background."""
from __future__ import annotations

import pytest

pytest.importorskip("pytestqt")

from app.demo import DEMO_DIR  # noqa: E402
from app.steps.images import ImagesPresenter  # noqa: E402
from app.steps.images.presenter import detection_summary, spec_fields, spec_string  # noqa: E402

OPTIONS = {"fallbacks": True, "rectify": True, "mirrored": False}


def test_spec_strings_round_trip_through_the_fields():
    spec = spec_string("charuco", 8, 11, 30.0, "mm", 22.0, "DICT_5X5_100")
    assert spec == "charuco:8x11:30mm:22mm:DICT_5X5_100"
    f = spec_fields(spec)
    assert spec_string(f["kind"], f["cols"], f["rows"], f["size"], f["unit"], f["marker"],
                       f["dictionary"]) == spec
    assert spec_fields("not a spec") is None


def test_images_are_added_once_and_a_bad_target_is_refused(ctx):
    p = ImagesPresenter(ctx)
    assert p.detect("chessboard:8x6:25mm", OPTIONS) is None
    assert ctx.messages[-1] == ("error", "open some images first")
    assert p.add_paths([DEMO_DIR / "ros_fisheye"]) == 10 and len(ctx.state.image_paths) == 10
    assert p.add_paths([DEMO_DIR / "ros_fisheye"]) == 0
    assert ctx.messages[-1] == ("info", "those images are already in the session")
    assert "smaller than the square" in p.set_target("charuco:8x11:30mm:35mm:DICT_5X5_100")
    assert p.set_target("chessboard:8x6:25mm") == "" and p.target_spec() == "chessboard:8x6:25mm"
    assert p.detect("charuco:8x11:30mm:35mm:DICT_5X5_100", OPTIONS) is None
    assert not ctx.runner.busy()


def test_detection_runs_in_the_background_and_replaces_the_matches(qtbot, ctx):
    p = ImagesPresenter(ctx)
    p.add_paths(sorted((DEMO_DIR / "ros_fisheye").iterdir())[:12])
    p.remove_paths(set(ctx.state.image_paths[2:]))
    assert len(ctx.state.image_paths) == 2
    seen = []
    p.control.progress.connect(lambda d, t, m: seen.append((d, t)))
    with qtbot.waitSignal(p.control.finished, timeout=120_000):
        assert p.detect("chessboard:8x6:25mm", OPTIONS) is not None
    ms = ctx.state.matches
    assert len(ms) == 2 and all(im.detection == "ok" and len(im) == 48 for im in ms.images.values())
    assert seen[0] == (0, 2) and seen[-1] == (2, 2)
    assert ctx.state.settings["detect_options"] == OPTIONS
    assert detection_summary(ms) == "Last detection: 2 ok — target chessboard:8x6:25mm"
    assert ctx.messages[-1] == ("info", "target found in 2 of 2 images")
