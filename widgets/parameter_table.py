"""A table of model parameters with their standard errors.

    t = ParameterTable()
    t.set_rows([("fx", 290.05, 0.41, "px"), ("k1", -0.0305, 0.0012, "")])
    t.cell_text(0, 2)      # '± 0.41'
"""
from __future__ import annotations

import numpy as np
from PySide6.QtWidgets import QAbstractItemView, QHeaderView, QTableWidget, QTableWidgetItem

HEADERS = ("parameter", "value", "standard error", "unit")


def fmt(v) -> str:
    """Six significant digits, '—' for NaN; a text as it is."""
    if isinstance(v, str):
        return v
    return "—" if not np.isfinite(v) else f"{v:.6g}"


class ParameterTable(QTableWidget):
    """Rows of (name, value (a number or a text), std, unit); a NaN std reads '—' (not
    recorded)."""

    def __init__(self, parent=None):
        super().__init__(0, len(HEADERS), parent)
        self.setHorizontalHeaderLabels(HEADERS)
        self.verticalHeader().setVisible(False)
        self.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)

    def set_rows(self, rows) -> None:
        self.setRowCount(len(rows))
        for k, (name, value, std, unit) in enumerate(rows):
            texts = (name, fmt(value), "—" if not np.isfinite(std) else f"± {fmt(std)}", unit)
            for j, text in enumerate(texts):
                self.setItem(k, j, QTableWidgetItem(text))

    def cell_text(self, row: int, col: int) -> str:
        item = self.item(row, col)
        return item.text() if item is not None else ""
