"""What every pipeline step shares: the context it works in, the page base of its view
with the "what to do first" state, and the layout helpers of the views.

A step is a presenter (``app/steps/X/presenter.py``: state, core calls, background jobs
through :class:`app.job_control.JobControl`, Qt signals; no widgets) plus a view
(``app/steps/X/view.py``: a :class:`StepPage` that builds the widgets, forwards user
input to the presenter and redraws from its state). The view shows either its content
or, when it has nothing to show yet, one sentence saying what to do first.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (QHBoxLayout, QLabel, QLayout, QPushButton, QStackedWidget,
                               QVBoxLayout, QWidget)

from app.jobs import JobRunner
from app.state import SessionState


@dataclass
class Context:
    """What a page may use: the state, the job runner, and the window's messages.

    info(text): a status-bar note; error(text): a message box (or the test's recorder);
    go_to(step_key): switch the visible step.
    """

    state: SessionState
    runner: JobRunner
    info: Callable[[str], None]
    error: Callable[[str], None]
    go_to: Callable[[str], None]


class StepPage(QWidget):
    """A step: a title, then either the content or a "what to do first" message."""

    key = ""
    title = ""
    #: redraw from the state each time the page is shown (pages that skip per-point updates)
    refresh_on_show = False
    status_changed = Signal()

    def __init__(self, ctx: Context, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        outer = QVBoxLayout(self)
        outer.setContentsMargins(14, 10, 14, 10)
        head = QLabel(self.title)
        head.setObjectName("stepTitle")
        outer.addWidget(head)
        self.stack = QStackedWidget()
        outer.addWidget(self.stack, 1)
        self.empty = QWidget()
        el = QVBoxLayout(self.empty)
        el.addStretch(1)
        self.empty_label = QLabel()
        self.empty_label.setObjectName("emptyState")
        self.empty_label.setWordWrap(True)
        self.empty_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        el.addWidget(self.empty_label)
        self.empty_button = QPushButton()
        self.empty_button.setObjectName("primary")
        self.empty_button.hide()
        el.addWidget(self.empty_button, 0, Qt.AlignmentFlag.AlignHCenter)
        el.addStretch(2)
        self.content = QWidget()
        self.stack.addWidget(self.empty)
        self.stack.addWidget(self.content)
        self._empty_action = None
        self.empty_button.clicked.connect(self._run_empty_action)

    def showEvent(self, ev):  # noqa: N802
        super().showEvent(ev)
        if self.refresh_on_show:
            self.refresh()

    def show_empty(self, text: str, button: str | None = None, action=None) -> None:
        self.empty_label.setText(text)
        self._empty_action = action
        self.empty_button.setVisible(bool(button))
        if button:
            self.empty_button.setText(button)
        self.stack.setCurrentWidget(self.empty)

    def show_content(self) -> None:
        self.stack.setCurrentWidget(self.content)

    def showing_content(self) -> bool:
        return self.stack.currentWidget() is self.content

    def _run_empty_action(self) -> None:
        if self._empty_action:
            self._empty_action()

    def badge(self) -> str:
        """A short status for the sidebar ("12 images", "RMS 0.31 px", …)."""
        return ""

    def gui_state(self) -> dict:
        """View settings saved with the session (sliders, selections)."""
        return {}

    def restore_gui_state(self, d: dict) -> None:
        """Apply :meth:`gui_state` output from a loaded session."""




def fill(lay, *items, margins: bool = True):
    """Add ``items`` to the layout ``lay`` in order — widgets, layouts, ``(widget,
    stretch)`` pairs, or ``None`` for a stretch — and return it; ``margins=False``
    removes its margins."""
    if not margins:
        lay.setContentsMargins(0, 0, 0, 0)
    for it in items:
        if it is None:
            lay.addStretch(1)
        elif isinstance(it, tuple):
            lay.addWidget(*it)
        elif isinstance(it, QLayout):
            lay.addLayout(it)
        else:
            lay.addWidget(it)
    return lay


def column(*items, margins: bool = False) -> tuple[QWidget, QVBoxLayout]:
    """A widget with a vertical layout (no margins unless ``margins``) of ``items`` (as
    :func:`fill`)."""
    w = QWidget()
    return w, fill(QVBoxLayout(w), *items, margins=margins)


def row(*items) -> QHBoxLayout:
    """A horizontal layout of ``items`` (as :func:`fill`)."""
    return fill(QHBoxLayout(), *items)
