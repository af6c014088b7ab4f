"""The workbench main window."""
from __future__ import annotations

import sys

from PySide6.QtWidgets import QApplication, QLabel, QMainWindow


class MainWindow(QMainWindow):
    def __init__(self, session: str | None = None):
        super().__init__()
        self.setWindowTitle("Raycal")
        self.resize(1400, 900)
        self.setCentralWidget(QLabel("Raycal workbench"))


def launch(session: str | None = None) -> int:
    app = QApplication.instance() or QApplication(sys.argv)
    win = MainWindow(session)
    win.show()
    return app.exec()
