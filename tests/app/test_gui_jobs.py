"""Background jobs: results, failures and cancellation arrive on the UI thread; the
work itself never runs there; fast requests are coalesced to the newest."""
from __future__ import annotations

import threading
import time

import pytest

pytest.importorskip("pytestqt")

from app.jobs import JobRunner, LatestOnly  # noqa: E402
from core.jobs import Reporter  # noqa: E402


def test_a_job_reports_progress_and_its_result_off_the_ui_thread(qtbot):
    runner = JobRunner()
    ui = threading.get_ident()
    seen, done = [], []

    def work(progress, cancel):
        for i in range(3):
            progress(i + 1, 3, f"item {i}")
        return threading.get_ident()

    runner.start("w", work, on_done=done.append, on_progress=lambda *a: seen.append(a))
    qtbot.waitUntil(lambda: not runner.busy(), timeout=5000)
    assert done and done[0] != ui
    assert seen == [(1, 3, "item 0"), (2, 3, "item 1"), (3, 3, "item 2")]


def test_a_failure_becomes_a_one_line_message(qtbot):
    runner = JobRunner()
    errors = []

    def work(progress, cancel):
        raise ValueError("image 3 has no target\nsecond line")

    job = runner.start("w", work, on_error=errors.append)
    qtbot.waitUntil(lambda: not runner.busy(), timeout=5000)
    assert job.state == "failed"
    assert errors == ["image 3 has no target"]


def test_cancel_stops_a_core_loop(qtbot):
    runner = JobRunner()
    cancelled, finished = [], []

    def work(progress, cancel):
        rep = Reporter(progress, cancel, total=1000)
        for _ in range(1000):
            time.sleep(0.005)
            rep.step("x")
        return "all done"

    job = runner.start("w", work, on_done=finished.append, on_cancel=lambda: cancelled.append(1))
    qtbot.waitUntil(lambda: job.state == "running", timeout=5000)
    job.cancel()
    qtbot.waitUntil(lambda: not runner.busy(), timeout=5000)
    assert job.state == "cancelled" and cancelled == [1] and finished == []


def test_latest_only_runs_the_newest_pending_request(qtbot):
    gate = threading.Event()
    ran = []

    def fn(req):
        if req == 0:
            gate.wait(5)
        ran.append(req)
        return req * 10

    lo = LatestOnly(fn)
    results = []
    lo.done.connect(lambda req, res: results.append((req, res)))
    for r in range(5):
        lo.submit(r)
    gate.set()
    qtbot.waitUntil(lambda: not lo.busy(), timeout=5000)
    assert ran == [0, 4] and results == [(0, 0), (4, 40)]


def test_garbage_is_collected_on_the_ui_thread_while_a_job_runs(qtbot):
    """A job allocating many reference cycles never triggers a collection in its own
    thread (where freeing a Qt object deadlocks): the collections of its run happen on
    the UI thread, and automatic collection is back on once the job has ended."""
    import gc

    from app import gc_guard

    runner = JobRunner()
    ui = threading.get_ident()
    threads = []

    def record(phase, info):
        if phase == "start":
            threads.append(threading.get_ident())

    def work(progress, cancel):
        for _ in range(20):
            for _ in range(5000):       # 100 k cycles: far above gc's threshold of 700
                a = []
                a.append(a)
            time.sleep(0.02)            # let the UI thread's timer run meanwhile
        return gc.isenabled()

    done = []
    was = gc.isenabled()
    gc.callbacks.append(record)
    try:
        runner.start("cycles", work, on_done=done.append)
        qtbot.waitUntil(lambda: not runner.busy(), timeout=20000)
    finally:
        gc.callbacks.remove(record)
    assert done == [False]                       # off while the job ran
    assert threads and set(threads) == {ui}      # every collection of the run on the UI thread
    assert gc.isenabled() == was and gc_guard.jobs_running() == 0


def test_the_end_of_a_short_job_costs_no_full_collection(qtbot, monkeypatch):
    """The last job's end turns automatic collection back on without collecting every
    generation on the UI thread (a full collection of a calibrated session's heap costs
    a tenth of a second, before the job's result is painted)."""
    import gc

    from app import gc_guard

    calls = []
    real = gc.collect
    monkeypatch.setattr(gc, "collect", lambda generation=2: calls.append(generation) or real(0))
    runner, done = JobRunner(), []
    for _ in range(3):
        runner.start("short", lambda progress, cancel: 1, on_done=done.append)
        qtbot.waitUntil(lambda: not runner.busy(), timeout=5000)
    assert done == [1, 1, 1] and gc_guard.jobs_running() == 0
    assert 2 not in calls
