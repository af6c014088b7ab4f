"""Cyclic garbage collection on the UI thread only, while background jobs run.

Python's cyclic collector runs in whichever thread happens to allocate when its
threshold is crossed. Run in a job's worker thread, it may free a PySide object caught in
a reference cycle (a widget, an action): Qt's destructor then holds Qt's object mutex in
that thread while Shiboken waits for the GIL, and the UI thread, holding the GIL, waits for
the same mutex to delete another object — the window freezes for good (seen in
``tests/app/test_gui_session.py``: a pool thread in ``QObject::~QObject`` waiting for the
GIL, the UI thread in ``QObject::~QObject`` waiting for the mutex).

So while any job runs, automatic collection is off and a UI-thread timer collects the young
generations every :data:`INTERVAL_MS` (and all of them every :data:`FULL_EVERY` ticks of jobs
running without a break); when the last job has ended, automatic collection is on again,
without a collection then: a full one costs 0.15 s of UI-thread CPU on a calibrated session
(265 k objects) and would delay the paint of every short job's result (a perspective view), and
the ticks leave only young garbage, which Python's own schedule collects.
:func:`job_started` / :func:`job_ended` are called on the UI thread by
:mod:`app.jobs` around every job.
"""
from __future__ import annotations

import gc

from PySide6.QtCore import QTimer

INTERVAL_MS = 200   # a collection of the young generations costs well under 1 ms
FULL_EVERY = 25     # ticks: a full collection after each 5 s of jobs running without a break

_state = {"jobs": 0, "was_enabled": True, "ticks": 0}
_timer: list[QTimer] = []


def _tick() -> None:
    _state["ticks"] += 1
    gc.collect(2 if _state["ticks"] % FULL_EVERY == 0 else 1)


def _the_timer() -> QTimer:
    if not _timer:
        t = QTimer()
        t.setInterval(INTERVAL_MS)
        t.timeout.connect(_tick)
        _timer.append(t)
    return _timer[0]


def job_started() -> None:
    """A job is about to start (UI thread): the first one turns automatic collection off."""
    if _state["jobs"] == 0:
        _state["was_enabled"] = gc.isenabled()
        _state["ticks"] = 0
        gc.disable()
        _the_timer().start()
    _state["jobs"] += 1


def job_ended() -> None:
    """A job has ended (UI thread): after the last one, automatic collection is back on."""
    if _state["jobs"] == 0:
        return
    _state["jobs"] -= 1
    if _state["jobs"] == 0:
        _the_timer().stop()
        if _state["was_enabled"]:
            gc.enable()


def jobs_running() -> int:
    """How many jobs the guard counts as running."""
    return _state["jobs"]
