"""Background jobs: every long operation runs in a ``QThreadPool`` worker.

A job is a plain function ``fn(progress, cancel) -> result`` (the ``core``
conventions of :mod:`core.jobs`: ``progress(done, total, message)``, ``cancel`` a
``threading.Event``). :class:`JobRunner` runs it off the UI thread and delivers
``progress`` / ``finished(result)`` / ``failed(message)`` / ``cancelled`` back on the
UI thread through Qt signals. The UI thread never runs the function itself. While
any job runs, Python's cyclic garbage collection happens on the UI thread only
(:mod:`app.gc_guard`: a collection in a worker thread that frees a Qt object deadlocks).

    runner = JobRunner()
    job = runner.start("Detecting", lambda progress, cancel: detect(..., progress, cancel),
                       on_done=show_result)
    job.cancel()                           # sets the event; core raises Cancelled

:class:`LatestOnly` coalesces fast-changing requests (a slider being dragged):
only the newest pending request runs once the current one finishes.
"""
from __future__ import annotations

import threading
import traceback

from PySide6.QtCore import QObject, QRunnable, QThreadPool, Signal

from app import gc_guard
from core.jobs import Cancelled


def user_message(exc: BaseException) -> str:
    """One line for the user: the exception's own message, its type when it has none."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    if isinstance(exc, (ValueError, OSError, KeyError)) and text:
        return text
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class JobSignals(QObject):
    progress = Signal(int, int, str)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()
    ended = Signal()  # after any of finished / failed / cancelled


class Job(QRunnable):
    """One run of ``fn(progress, cancel)`` in the pool; signals arrive on the UI thread."""

    def __init__(self, name: str, fn):
        super().__init__()  # auto-deleted by the pool once run() has returned
        self.name, self.fn = name, fn
        self.signals = JobSignals()
        self.cancel_event = threading.Event()
        self.result = None
        self.error: str | None = None
        self.state = "pending"  # pending, running, done, failed, cancelled

    def cancel(self) -> None:
        self.cancel_event.set()

    def _progress(self, done: int, total: int, message: str = "") -> None:
        self.signals.progress.emit(int(done), int(total), str(message))
        if self.cancel_event.is_set():
            raise Cancelled("cancelled")

    def run(self) -> None:  # worker thread
        self.state = "running"
        try:
            result = self.fn(self._progress, self.cancel_event)
        except Cancelled:
            self.state = "cancelled"
            self.signals.cancelled.emit()
        except Exception as e:  # reported as a message in the window, never a crash
            self.state, self.error = "failed", user_message(e)
            traceback.print_exc()
            self.signals.failed.emit(self.error)
        else:
            if self.cancel_event.is_set():
                self.state = "cancelled"
                self.signals.cancelled.emit()
            else:
                self.state, self.result = "done", result
                self.signals.finished.emit(result)
        self.signals.ended.emit()


class JobRunner(QObject):
    """Starts jobs on a thread pool and tells the window what is running.

    ``started(job)`` and ``ended(job)`` let the status bar show a progress bar with a
    Cancel button while a job runs.
    """

    started = Signal(object)
    ended = Signal(object)

    def __init__(self, parent=None, pool: QThreadPool | None = None):
        super().__init__(parent)
        self.pool = pool or QThreadPool.globalInstance()
        self.active: list[Job] = []

    def start(self, name: str, fn, on_done=None, on_error=None, on_cancel=None,
              on_progress=None) -> Job:
        job = Job(name, fn)
        if on_done:
            job.signals.finished.connect(on_done)
        if on_error:
            job.signals.failed.connect(on_error)
        if on_cancel:
            job.signals.cancelled.connect(on_cancel)
        if on_progress:
            job.signals.progress.connect(on_progress)
        job.signals.ended.connect(lambda j=job: self._ended(j))
        self.active.append(job)
        self.started.emit(job)
        gc_guard.job_started()
        self.pool.start(job)
        return job

    def _ended(self, job: Job) -> None:
        if job in self.active:
            self.active.remove(job)
            gc_guard.job_ended()
        self.ended.emit(job)

    def busy(self) -> bool:
        return bool(self.active)

    def cancel_all(self) -> None:
        for j in list(self.active):
            j.cancel()

    def wait(self, msecs: int = -1) -> bool:
        return self.pool.waitForDone(msecs)


class LatestOnly(QObject):
    """Run ``fn(request)`` in the pool, keeping only the newest pending request.

    ``submit(req)`` while a run is in progress replaces any waiting request; when the
    run ends, the newest one starts. ``done(request, result)`` / ``failed(message)``
    arrive on the UI thread.
    """

    done = Signal(object, object)
    failed = Signal(str)

    def __init__(self, fn, parent=None, pool: QThreadPool | None = None):
        super().__init__(parent)
        self.fn = fn
        self.pool = pool or QThreadPool.globalInstance()
        self._running: Job | None = None
        self._pending = None
        self._has_pending = False
        self._alive: set[Job] = set()

    def submit(self, request) -> None:
        if self._running is not None:
            self._pending, self._has_pending = request, True
            return
        self._launch(request)

    def busy(self) -> bool:
        return self._running is not None or self._has_pending

    def _launch(self, request) -> None:
        job = Job("render", lambda progress, cancel, r=request: (r, self.fn(r)))
        job.signals.finished.connect(lambda res: self._finished(res[0], res[1]))
        job.signals.failed.connect(self._failed)
        # keep the runnable alive until its thread has left run()
        self._alive.add(job)
        job.signals.ended.connect(lambda j=job: self._release(j))
        self._running = job
        gc_guard.job_started()
        self.pool.start(job)

    def _release(self, job: Job) -> None:
        if job in self._alive:
            self._alive.discard(job)
            gc_guard.job_ended()

    def _next(self) -> None:
        """The run ended: start the newest waiting request, if any."""
        self._running = None
        if self._has_pending:
            req, self._pending, self._has_pending = self._pending, None, False
            self._launch(req)

    def _finished(self, request, result) -> None:
        self._next()
        self.done.emit(request, result)  # busy() now tells whether a newer one runs

    def _failed(self, message: str) -> None:
        self._next()
        self.failed.emit(message)
