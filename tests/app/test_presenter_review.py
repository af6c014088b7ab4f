"""The review presenter without a window: every correction is an undoable core edit of
the image on show; the core's refusals become messages and leave the set unchanged."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from app.steps.review import ReviewPresenter  # noqa: E402
from app.steps.review.presenter import image_status  # noqa: E402
from core.calib.compare import calibrate  # noqa: E402
from core.matches import EDITED, REJECTED  # noqa: E402


@pytest.fixture
def presenter(ctx, sim_matches):
    ms, _cam = sim_matches
    ctx.state.set_matches(ms.copy())  # the session-wide set stays unedited
    p = ReviewPresenter(ctx)
    p.set_current(ctx.state.matches.ids()[0])
    return p


def test_edits_go_through_the_undo_stack(ctx, presenter):
    p, st = presenter, ctx.state
    im = p.image()
    before = im.pixels[3].copy()
    assert p.move_point(3, before[0] + 1.0, before[1] - 0.5)
    np.testing.assert_allclose(p.image().pixels[3], before + [1.0, -0.5])
    assert p.image().point_status[3] == EDITED and image_status(p.image()) == "edited"
    st.undo_stack.undo()
    np.testing.assert_array_equal(p.image().pixels[3], before)
    n = st.undo_stack.count()
    assert not p.move_point(999, 1.0, 1.0)
    assert ctx.messages[-1][0] == "error" and "no point 999" in ctx.messages[-1][1]
    assert st.undo_stack.count() == n


def test_delete_add_and_reject(ctx, presenter):
    p = presenter
    n = len(p.image())
    pid, px = int(p.image().point_ids[0]), p.image().pixels[0].copy()
    assert p.missing_ids() == [i for i in range(48) if i not in set(p.image().point_ids.tolist())]
    assert p.delete_point(0) and len(p.image()) == n - 1 and pid in p.missing_ids()
    assert p.add_point(px[0], px[1], pid) and len(p.image()) == n
    assert not p.add_point(1.0, 1.0, 4800)
    assert "no point id 4800" in ctx.messages[-1][1]
    assert p.reject_image() and p.image().status == REJECTED and p.rejected()
    assert not p.reject_image()  # already rejected
    p.toggle_reject()
    assert not p.rejected()


def test_residuals_follow_the_model_in_use(ctx, presenter):
    p, st = presenter, ctx.state
    assert p.residuals(p.current) is None
    st.set_calibration("pinhole", calibrate(st.matches, "pinhole"))
    res = p.residuals(p.current)
    assert res.shape == (len(p.image()),) and np.sqrt(np.mean(res ** 2)) < 0.3  # 0.1 px noise
    lines = p.describe(2)
    assert lines[0] == f"<b>{p.current}</b>" and any(x.startswith("this image: RMS") for x in lines)
    assert any(x.startswith("<br><b>point 2</b>") for x in lines)


def test_edge_width_measured_for_the_image_on_show(ctx):
    """Detection leaves OpenCV's edge width out (its cost); Review measures it on the image
    it shows (RGB, as the image cache holds it), wider for a blurred view, and drops it
    once the image no longer holds the whole board."""
    import cv2

    from core.matches import MatchSet
    from core.models import PinholeModel
    from core.sim.render import direction, facing_pose, render_board
    from core.targets import detect_image, parse_target

    board = parse_target("chessboard:9x6:25mm")
    cam = PinholeModel(fx=500, fy=500, cx=319.5, cy=239.5, image_size=(640, 480))
    img = render_board(cam, *facing_pose(board, direction(0, 0), 450, (15, -10, 0)), board)[0]
    ms = MatchSet(target=board.spec, image_size=(640, 480))
    widths = []
    for name, gray in (("sharp", img), ("blurred", cv2.GaussianBlur(img, (0, 0), 2.5))):
        im = detect_image(gray, board, image_id=name)
        assert "sharpness_px" not in im.quality
        ms.add_image(im)
        ctx.state.set_matches(ms)
        p = ReviewPresenter(ctx)
        p.set_current(name)
        rgb = cv2.cvtColor(gray, cv2.COLOR_GRAY2RGB)
        line = [x for x in p.describe(None, rgb) if x.startswith("edge width px: ")]
        assert len(line) == 1 and not any("edge width" in x for x in p.describe(None))
        widths.append(float(line[0].split(": ")[1]))
    assert 0 < widths[0] < 4 and widths[1] > widths[0] + 1
    assert p.delete_point(0) and not any("edge width" in x for x in p.describe(None, rgb))
