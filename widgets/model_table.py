"""The model comparison table: one row per model, the recommended one marked.

    table = ModelTable()
    table.set_rows([{"model": "fisheye", "kind": "central", "rms_px": 0.31, ...}, ...],
                   recommended="fisheye", chosen=None)
    table.model_selected.connect(lambda name: ...)
"""
from __future__ import annotations

import math

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor, QFont
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QTableWidget, QTableWidgetItem

COLUMNS = [("model", "model"), ("kind", "kind"), ("rms_px", "RMS px"), ("median_px", "median px"),
           ("p95_px", "p95 px"), ("cv_rms_px", "CV RMS px"), ("cv_common_rms_px", "CV common px"),
           ("n_params", "parameters"), ("time_s", "time s")]


def _fmt(key: str, v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        return f"{v:.2f}" if key == "time_s" else f"{v:.3f}"
    return str(v)


class ModelTable(QTableWidget):
    model_selected = Signal(str)

    def __init__(self, parent=None):
        super().__init__(0, len(COLUMNS), parent)
        self.setHorizontalHeaderLabels([c[1] for c in COLUMNS])
        self.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.verticalHeader().setVisible(False)
        self.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.horizontalHeader().setSectionResizeMode(0, QHeaderView.ResizeMode.ResizeToContents)
        self.names: list[str] = []
        self.itemSelectionChanged.connect(self._selected)

    def set_rows(self, rows: list[dict], recommended: str | None, chosen: str | None) -> None:
        keep = self.selected_name()
        self.blockSignals(True)
        self.setRowCount(len(rows))
        self.names = [r["model"] for r in rows]
        bold = QFont()
        bold.setBold(True)
        for i, r in enumerate(rows):
            for j, (key, _title) in enumerate(COLUMNS):
                text = _fmt(key, r.get(key))
                if key == "model":
                    marks = (" ★ recommended" if r["model"] == recommended else "") + \
                            (" ✓ in use" if r["model"] == chosen else "")
                    text += marks
                item = QTableWidgetItem(text)
                item.setData(Qt.ItemDataRole.UserRole, r["model"])
                if j > 1:
                    item.setTextAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
                if r["model"] == recommended:
                    item.setFont(bold)
                    item.setForeground(QColor(255, 196, 64))
                self.setItem(i, j, item)
        self.blockSignals(False)
        target = keep if keep in self.names else (chosen if chosen in self.names else recommended)
        if target in self.names:
            self.selectRow(self.names.index(target))

    def selected_name(self) -> str | None:
        rows = self.selectionModel().selectedRows() if self.selectionModel() else []
        return self.names[rows[0].row()] if rows else None

    def select_name(self, name: str) -> None:
        if name in self.names:
            self.selectRow(self.names.index(name))

    def _selected(self) -> None:
        name = self.selected_name()
        if name:
            self.model_selected.emit(name)
