"""One step's background job: start it, follow it, cancel it — written once.

A presenter owns a :class:`JobControl`; it starts at most one job at a time through
the window's :class:`app.jobs.JobRunner` and re-emits the job's life as its own
signals, so the presenter keeps only what to do with a result and a view binds a
:class:`widgets.run_control.RunControl` to it through signals::

    control = JobControl(ctx.runner)
    control.finished.connect(self._calibrated)
    control.start("Calibrating generic-central", lambda progress, cancel: ...)
    view.run_control.bind(control)   # Run / Cancel / progress follow the job

Signals: ``busy_changed(bool)`` (True when a job starts, False when it ends, before the
outcome signal), ``progress(done, total, message)``, then one of ``finished(result)``,
``failed(message)`` or ``cancelled()``.
"""
from __future__ import annotations

from PySide6.QtCore import QObject, Signal

from app.jobs import Job, JobRunner


class JobControl(QObject):
    """At most one running job of a step, its signals re-emitted on the UI thread."""

    busy_changed = Signal(bool)
    progress = Signal(int, int, str)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()

    def __init__(self, runner: JobRunner, parent=None):
        super().__init__(parent)
        self.runner = runner
        self.job: Job | None = None

    def busy(self) -> bool:
        return self.job is not None

    def start(self, name: str, fn) -> Job | None:
        """Run ``fn(progress, cancel)`` in the background; None while a job still runs."""
        if self.job is not None:
            return None
        self.job = self.runner.start(name, fn, on_done=lambda r: self._end(self.finished, r),
                                     on_error=lambda m: self._end(self.failed, m),
                                     on_cancel=lambda: self._end(self.cancelled),
                                     on_progress=self.progress.emit)
        self.busy_changed.emit(True)
        return self.job

    def cancel(self) -> None:
        if self.job is not None:
            self.job.cancel()

    def _end(self, outcome, *args) -> None:
        self.job = None
        self.busy_changed.emit(False)
        outcome.emit(*args)
