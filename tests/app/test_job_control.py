"""One job at a time per step: JobControl re-emits its job's life, RunControl shows it."""
from __future__ import annotations

import threading

import pytest

pytest.importorskip("pytestqt")

from app.job_control import JobControl  # noqa: E402
from app.jobs import JobRunner  # noqa: E402
from widgets.run_control import RunControl  # noqa: E402


def test_a_job_runs_alone_and_the_control_follows_it(qtbot):
    control = JobControl(JobRunner())
    widget = RunControl("Run", fmt="{message}", done_text="done")
    qtbot.addWidget(widget)
    widget.bind(control)
    gate, busy, results = threading.Event(), [], []
    control.busy_changed.connect(busy.append)
    control.finished.connect(results.append)

    def work(progress, cancel):
        progress(1, 4, "first")
        gate.wait(5)
        return 42

    assert control.start("w", work) is not None
    assert control.start("again", work) is None  # refused while the first runs
    assert busy == [True] and widget.cancel_btn.isEnabled() and not widget.run_btn.isEnabled()
    qtbot.waitUntil(lambda: widget.progress.value() == 1, timeout=5000)
    assert widget.progress.maximum() == 4 and widget.progress.format() == "first"
    gate.set()
    qtbot.waitUntil(lambda: not control.busy(), timeout=5000)
    assert results == [42] and busy == [True, False]
    assert widget.run_btn.isEnabled() and not widget.cancel_btn.isEnabled()
    assert widget.progress.format() == "done"


def test_cancel_from_the_widget_stops_the_job(qtbot):
    control = JobControl(JobRunner())
    widget = RunControl("Run")
    qtbot.addWidget(widget)
    widget.bind(control)
    cancelled = []
    control.cancelled.connect(lambda: cancelled.append(1))

    def work(progress, cancel):
        while True:
            progress(0, 0, "")
            cancel.wait(0.01)

    control.start("w", work)
    qtbot.waitUntil(lambda: control.job.state == "running", timeout=5000)
    widget.cancel_btn.click()
    qtbot.waitUntil(lambda: not control.busy(), timeout=5000)
    assert cancelled == [1] and widget.progress.maximum() == 1  # the activity bar stopped
