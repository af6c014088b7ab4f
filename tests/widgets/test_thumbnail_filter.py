"""The review thumbnail list: filter by status, keep the current image, step through."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from widgets.thumbnails import ThumbItem, ThumbnailList  # noqa: E402

ITEMS = [ThumbItem("a", np.zeros((20, 30), np.uint8), "ok", 48, "auto"),
         ThumbItem("b", None, "no target", 0, "failed"),
         ThumbItem("c", np.zeros((20, 30, 3), np.uint8), "ok", 47, "edited"),
         ThumbItem("d", None, "ok", 48, "rejected"),
         ThumbItem("e", None, "ok", 48, "auto")]


@pytest.mark.parametrize("status, shown", [("all", list("abcde")), ("auto", ["a", "e"]),
                                           ("failed", ["b"]), ("rejected", ["d"])])
def test_filter_shows_only_that_status(qtbot, status, shown):
    lst = ThumbnailList()
    qtbot.addWidget(lst)
    lst.set_items(ITEMS)
    lst.set_filter(status)
    assert lst.visible_ids() == shown


def test_current_image_survives_updates_and_steps(qtbot):
    lst = ThumbnailList()
    qtbot.addWidget(lst)
    seen = []
    lst.current_changed.connect(seen.append)
    lst.set_items(ITEMS)
    lst.set_current("c")
    lst.update_item(ThumbItem("c", None, "ok", 46, "edited"))
    assert lst.current_id() == "c" and "46 points" in lst.currentItem().text()
    lst.step(1)
    lst.step(1)
    assert lst.current_id() == "e"
    lst.step(1)  # stays on the last one
    assert lst.current_id() == "e" and seen[-1] == "e"
