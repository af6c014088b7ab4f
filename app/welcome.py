"""The welcome page: what a first run (or any start without a session) offers.

Open the bundled demo (one of its sets), open a folder of images, import matches
from a correspondences CSV, open a session, or one of the recent sessions. The page
only asks: each choice is a signal the main window acts on. :meth:`WelcomePage.refresh`
re-reads the recent sessions; entries dropped as gone or corrupt are named in
``note`` (never an exception).
"""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QIcon
from PySide6.QtWidgets import (QComboBox, QFrame, QGridLayout, QHBoxLayout, QLabel,
                               QListWidget, QListWidgetItem, QPushButton, QVBoxLayout, QWidget)

import resources
from app import __version__, demo, paths


class WelcomePage(QWidget):
    demo_requested = Signal(str)      # a demo set key
    folder_requested = Signal()       # open a folder of images
    import_requested = Signal()       # import matches (CSV)
    session_requested = Signal()      # open a session folder (dialog)
    recent_requested = Signal(str)    # a recent session's path
    new_requested = Signal()          # an empty session

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setObjectName("welcome")
        outer = QVBoxLayout(self)
        outer.setContentsMargins(60, 40, 60, 40)
        outer.addLayout(self._header())
        cols = QHBoxLayout()
        cols.setSpacing(40)
        cols.addWidget(self._start_panel(), 1)
        cols.addWidget(self._recent_panel(), 1)
        outer.addLayout(cols, 1)
        self.refresh()

    def _header(self) -> QHBoxLayout:
        row = QHBoxLayout()
        logo = QLabel()
        logo.setPixmap(QIcon(str(resources.path("icons", "raycal.svg"))).pixmap(QSize(72, 72)))
        row.addWidget(logo)
        title = QLabel(f"<h1>Welcome to Raycal</h1><p>Calibrate any camera — pinhole, fisheye, "
                       f"catadioptric, rigs, non-central optics — with generic imaging models. "
                       f"Version {__version__}.</p>")
        title.setWordWrap(True)
        row.addWidget(title, 1)
        return row

    def _start_panel(self) -> QFrame:
        box = QFrame()
        box.setObjectName("welcome_start")
        lay = QGridLayout(box)
        lay.addWidget(QLabel("<h2>Start</h2>"), 0, 0, 1, 2)
        self.demo_sets = QComboBox()
        for s in demo.demo_sets():
            self.demo_sets.addItem(s["title"], s["key"])
        k = self.demo_sets.findData(demo.DEFAULT_SET)
        self.demo_sets.setCurrentIndex(max(k, 0))
        self.btn_demo = QPushButton("Open the demo")
        self.btn_demo.setDefault(True)
        self.btn_demo.setEnabled(self.demo_sets.count() > 0)
        self.btn_demo.clicked.connect(lambda: self.demo_requested.emit(self.demo_sets.currentData()))
        lay.addWidget(self.btn_demo, 1, 0)
        lay.addWidget(self.demo_sets, 1, 1)
        buttons = (("Open a folder of images…", "calibration images of a target: detect, "
                    "review, calibrate", self.folder_requested),
                   ("Import matches…", "a correspondences CSV: image,u,v,X,Y,Z[,point_id]",
                    self.import_requested),
                   ("Open a session…", "a NAME.raycal folder", self.session_requested),
                   ("New empty session", "start from the Images & target step", self.new_requested))
        self.buttons = {}
        for row, (text, hint, signal) in enumerate(buttons, start=2):
            b = QPushButton(text)
            b.clicked.connect(signal.emit)
            self.buttons[text.rstrip("…")] = b
            lay.addWidget(b, row, 0)
            lay.addWidget(QLabel(hint), row, 1)
        lay.setRowStretch(len(buttons) + 2, 1)
        lay.setColumnStretch(1, 1)
        return box

    def _recent_panel(self) -> QFrame:
        box = QFrame()
        lay = QVBoxLayout(box)
        lay.addWidget(QLabel("<h2>Recent sessions</h2>"))
        self.recent = QListWidget()
        self.recent.setObjectName("welcome_recent")
        self.recent.setSpacing(4)
        self.recent.itemActivated.connect(self._recent_activated)
        lay.addWidget(self.recent, 1)
        self.note = QLabel()
        self.note.setWordWrap(True)
        self.note.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        lay.addWidget(self.note)
        return box

    def refresh(self, notes: list[str] | None = None) -> list[str]:
        """Re-read the recent sessions; ``notes`` (and those of entries dropped now) are
        shown under the list. Returns the sessions listed."""
        notes = list(notes or [])
        items = paths.recent_sessions(notes)
        self.recent.clear()
        for p in items:
            it = QListWidgetItem(f"{Path(p).name}\n{Path(p).parent}")
            it.setData(Qt.ItemDataRole.UserRole, p)
            it.setToolTip(p)
            self.recent.addItem(it)
        if not items:
            it = QListWidgetItem("No recent sessions yet: they appear here once saved or opened.")
            it.setFlags(Qt.ItemFlag.NoItemFlags)
            self.recent.addItem(it)
        self.note.setText("\n".join(notes))
        return items

    def _recent_activated(self, item: QListWidgetItem) -> None:
        p = item.data(Qt.ItemDataRole.UserRole)
        if p:
            self.recent_requested.emit(p)
