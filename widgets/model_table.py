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

from core.calib.compare import CV_CAP, MIN_COVERAGE, ineligible

COLUMNS = [("model", "model"), ("kind", "kind"), ("rms_px", "RMS px"), ("median_px", "median px"),
           ("p95_px", "p95 px"), ("cv_rms_px", "CV RMS px"), ("cv_coverage", "CV coverage"),
           ("cv_failed_folds", "failed folds"), ("n_params", "parameters"), ("time_s", "time s")]

HEADER_TIPS = {
    "cv_rms_px": "Cross-validation RMS (5 folds, image i in fold i mod 5): each fold calibrated "
                 "on the other images alone, each held-out image posed with the model frozen; "
                 "√(Σ‖e‖²/N) over every held-out observation, none rejected — one without a "
                 "prediction counts at the stated penalty.",
    "cv_coverage": "Fraction of the held-out observations the model predicts. Below "
                   f"{100 * MIN_COVERAGE:g} % the model is not recommended.",
    "cv_failed_folds": "Cross-validation folds whose calibration failed; their observations "
                       "count as unpredicted. A model with a failed fold is not recommended.",
}


def _fmt(key: str, v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        if key == "cv_coverage":
            return f"{100 * v:.1f} %"
        return f"{v:.2f}" if key == "time_s" else f"{v:.3f}"
    return str(v)


def cell_tip(key: str, r: dict) -> str:
    """The tooltip of a cell: for the CV RMS its penalty and the secondary figure."""
    if key == "cv_rms_px" and isinstance(r.get("cv_rms_px"), float):
        tip = HEADER_TIPS[key]
        pen = r.get("cv_penalty_px")
        if isinstance(pen, float) and math.isfinite(pen):
            tip += (f"\nPenalty for an unpredicted observation: {pen:.3f} px "
                    f"({CV_CAP:g} × the median error).")
        common = r.get("cv_common_capped_rms_px")
        if isinstance(common, float) and math.isfinite(common):
            tip += (f"\nSecondary figure, not used alone for the recommendation — RMS over the "
                    f"held-out observations every compared model predicts, each error capped "
                    f"at {CV_CAP:g} × their median: {common:.3f} px.")
        return tip
    if key == "model":
        why = ineligible(r) if "cv_coverage" in r else None
        return "\n".join(([f"not recommended: {why}"] if why else [])
                         + [str(w) for w in r.get("warnings") or ()])
    return HEADER_TIPS.get(key, "")


def marks(r: dict, recommended: str | None, chosen: str | None) -> str:
    """What follows a model's name: recommended, in use, not eligible, overfits."""
    out = (" ★ recommended" if r["model"] == recommended else "") + \
          (" ✓ in use" if r["model"] == chosen else "")
    if "cv_coverage" in r and ineligible(r):
        out += " ⚠ not eligible"
    if any(str(w).startswith("overfits") for w in r.get("warnings") or ()):
        out += " ⚠ overfits"
    return out


class ModelTable(QTableWidget):
    model_selected = Signal(str)

    def __init__(self, parent=None):
        super().__init__(0, len(COLUMNS), parent)
        self.setHorizontalHeaderLabels([c[1] for c in COLUMNS])
        for j, (key, _title) in enumerate(COLUMNS):
            if key in HEADER_TIPS:
                self.horizontalHeaderItem(j).setToolTip(HEADER_TIPS[key])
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
                    text += marks(r, recommended, chosen)
                item = QTableWidgetItem(text)
                item.setData(Qt.ItemDataRole.UserRole, r["model"])
                item.setToolTip(cell_tip(key, r))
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
