"""Run / Cancel / progress: the control row of every step that runs a background job.

    control = RunControl("Calibrate", stacked=True)
    control.row.insertWidget(0, model_combo, 1)    # extra widgets share the button row
    control.run_clicked.connect(presenter.run)
    control.cancel_clicked.connect(presenter.cancel)
    presenter.busy_changed.connect(control.set_busy)
    presenter.progress.connect(control.set_progress)

``bind(source)`` makes the last three connections for any object with
``busy_changed(bool)`` / ``progress(int, int, str)`` signals and a ``cancel()`` method
(``app.job_control.JobControl``).
The widget knows nothing of the job: it only shows what the signals say.
"""
from __future__ import annotations

from PySide6.QtCore import Signal
from PySide6.QtWidgets import QHBoxLayout, QProgressBar, QPushButton, QVBoxLayout, QWidget


class RunControl(QWidget):
    """A primary Run button, a Cancel button and a progress bar.

    stacked: the progress bar under the button row (else at its right, stretched);
    fmt: the bar's text, ``{message}`` replaced by the job's progress message (an empty
    result shows the percentage); done_text: the bar's text once a job has ended.
    """

    run_clicked = Signal()
    cancel_clicked = Signal()

    def __init__(self, run_text: str, stacked: bool = False, fmt: str = "%p%",
                 done_text: str | None = None, run_stretch: int = 0, parent=None):
        super().__init__(parent)
        self.fmt, self.done_text = fmt, done_text
        self.run_btn = QPushButton(run_text)
        self.run_btn.setObjectName("primary")
        self.cancel_btn = QPushButton("Cancel")
        self.cancel_btn.setEnabled(False)
        self.progress = QProgressBar()
        self.progress.setFormat(self.text_for(""))
        self.row = QHBoxLayout()
        self.row.setContentsMargins(0, 0, 0, 0)
        self.row.addWidget(self.run_btn, run_stretch)
        self.row.addWidget(self.cancel_btn)
        if stacked:
            outer = QVBoxLayout(self)
            outer.addLayout(self.row)
            outer.addWidget(self.progress)
        else:
            outer = QHBoxLayout(self)
            outer.addLayout(self.row)
            self.row.addWidget(self.progress, 1)
        outer.setContentsMargins(0, 0, 0, 0)
        self.run_btn.clicked.connect(self.run_clicked)
        self.cancel_btn.clicked.connect(self.cancel_clicked)

    def bind(self, source) -> None:
        """Follow ``source``'s ``busy_changed`` / ``progress`` signals; Cancel calls its
        ``cancel()``."""
        source.busy_changed.connect(self.set_busy)
        source.progress.connect(self.set_progress)
        self.cancel_clicked.connect(source.cancel)

    def text_for(self, message: str) -> str:
        return self.fmt.format(message=message).strip() or "%p%"

    def set_busy(self, busy: bool) -> None:
        """A job started (the bar shows activity until its first progress) or ended."""
        self.run_btn.setEnabled(not busy)
        self.cancel_btn.setEnabled(busy)
        if busy:
            self.progress.setRange(0, 0)
            self.progress.setFormat(self.text_for(""))
            return
        if self.progress.maximum() == 0:
            self.progress.setRange(0, 1)
            self.progress.setValue(1)
        if self.done_text:
            self.progress.setFormat(self.done_text)

    def set_progress(self, done: int, total: int, message: str) -> None:
        if total > 0:
            self.progress.setRange(0, total)
            self.progress.setValue(done)
        self.progress.setFormat(self.text_for(message))
