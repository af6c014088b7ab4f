"""The control boxes of the mixed-cameras page: cameras, correspondences, F, calibration.

Widgets only: each box lays out its inputs and buttons; the page connects them to the
presenter.
"""
from __future__ import annotations

from PySide6.QtWidgets import (QButtonGroup, QCheckBox, QComboBox, QDoubleSpinBox,
                               QFormLayout, QGridLayout, QGroupBox, QHBoxLayout, QLabel,
                               QLineEdit, QPushButton, QRadioButton, QVBoxLayout)

from app.steps.mixed.texts import KINDS
from widgets.run_control import RunControl


def spin(lo: float, hi: float, value: float = 0.0) -> QDoubleSpinBox:
    """A pixel input with two decimals."""
    s = QDoubleSpinBox()
    s.setRange(lo, hi)
    s.setDecimals(2)
    s.setValue(value)
    s.setMinimumWidth(72)
    return s


def row_of(*widgets, stretch: bool = False) -> QHBoxLayout:
    """A horizontal row of the widgets (the last one stretched when ``stretch``)."""
    row = QHBoxLayout()
    for w in widgets:
        row.addWidget(w)
    if stretch:
        row.addStretch(1)
    return row


class CamerasBox(QGroupBox):
    """The kind and the Load button of each image, the pair's catalogue entry, the demo."""

    def __init__(self, parent=None):
        super().__init__("Cameras", parent)
        grid = QGridLayout(self)
        self.kind_box: dict[int, QComboBox] = {}
        self.load_btn: dict[int, QPushButton] = {}
        for side in (1, 2):
            grid.addWidget(QLabel(f"Image {side}"), side - 1, 0)
            box = QComboBox()
            for label, kind in KINDS:
                box.addItem(label, kind)
            grid.addWidget(box, side - 1, 1)
            btn = QPushButton("Load…")
            grid.addWidget(btn, side - 1, 2)
            self.kind_box[side], self.load_btn[side] = box, btn
        self.spec_label = QLabel()
        self.spec_label.setWordWrap(True)
        grid.addWidget(self.spec_label, 2, 0, 1, 3)
        self.demo_btn = QPushButton("Open the demo pair")
        grid.addWidget(self.demo_btn, 3, 0, 1, 3)

    def kinds(self) -> tuple[str, str]:
        return self.kind_box[1].currentData(), self.kind_box[2].currentData()

    def show_kinds(self, kinds: tuple[str, str]) -> None:
        """Select the kinds without announcing a change."""
        for side, k in zip((1, 2), kinds):
            box = self.kind_box[side]
            box.blockSignals(True)
            box.setCurrentIndex(box.findData(k))
            box.blockSignals(False)


class CorrespondencesBox(QGroupBox):
    """Count, CSV import/export, board specs, detection, SIFT, the click mode, edits."""

    def __init__(self, parent=None):
        super().__init__("Correspondences", parent)
        lay = QVBoxLayout(self)
        self.count_label = QLabel()
        lay.addWidget(self.count_label)
        self.import_btn, self.export_btn = QPushButton("Import CSV…"), QPushButton("Export CSV…")
        lay.addLayout(row_of(self.import_btn, self.export_btn))
        self.targets_edit = QLineEdit("chessboard:9x6:25mm")
        self.targets_edit.setToolTip("Target specs, comma separated: one board each (a plane each)")
        lay.addWidget(self.targets_edit)
        self.detect_btn = QPushButton("Detect boards")
        self.sift_btn = QPushButton("Match SIFT features")
        lay.addLayout(row_of(self.detect_btn, self.sift_btn))
        self.explore_radio = QRadioButton("Explore: a click draws its epipolar curve")
        self.edit_radio = QRadioButton("Edit: click image 1, then image 2, to add a pair")
        self.explore_radio.setChecked(True)
        group = QButtonGroup(self)
        group.addButton(self.explore_radio)
        group.addButton(self.edit_radio)
        lay.addWidget(self.explore_radio)
        lay.addWidget(self.edit_radio)
        self.delete_btn = QPushButton("Delete pair")
        self.delete_btn.setToolTip("Delete the selected pair (Del)")
        self.undo_btn, self.redo_btn = QPushButton("Undo"), QPushButton("Redo")
        self.undo_btn.setEnabled(False)
        self.redo_btn.setEnabled(False)
        lay.addLayout(row_of(self.delete_btn, self.undo_btn, self.redo_btn))

    def specs(self) -> list[str]:
        """The board specs typed, one per board."""
        return [s.strip() for s in self.targets_edit.text().split(",") if s.strip()]


class FundamentalBox(QGroupBox):
    """RANSAC option and threshold, Estimate F, Cancel and the progress of the running job."""

    def __init__(self, parent=None):
        super().__init__("Fundamental matrix", parent)
        lay = QVBoxLayout(self)
        self.ransac_box = QCheckBox("RANSAC, threshold")
        self.ransac_box.setChecked(True)
        self.threshold = QDoubleSpinBox()
        self.threshold.setRange(0.05, 50.0)
        self.threshold.setValue(1.5)
        self.threshold.setSuffix(" px")
        self.threshold.setSingleStep(0.25)
        lay.addLayout(row_of(self.ransac_box, self.threshold, stretch=True))
        self.run_control = RunControl("Estimate F")
        self.estimate_btn = self.run_control.run_btn
        lay.addWidget(self.run_control)


class CalibrationBox(QGroupBox):
    """Para from a plane H, from F + centre, from F alone; the calibration transfer."""

    def __init__(self, parent=None):
        super().__init__("Calibration", parent)
        lay = QVBoxLayout(self)
        self.plane_box = QComboBox()
        self.homog_btn = QPushButton("Para from plane H")
        self.homog_btn.setToolTip("Estimate the 3×4 plane homography para → other view from the "
                                  "plane's pairs (≥ 6) and read (r, x0, y0) from its null vector")
        row = row_of(QLabel("Plane"))
        row.addWidget(self.plane_box, 1)
        row.addWidget(self.homog_btn)
        lay.addLayout(row)
        self.cx0, self.cy0 = spin(0, 1e5), spin(0, 1e5)
        self.centre_btn = QPushButton("Para from F + centre")
        self.centre_btn.setToolTip("One F and a known image centre (e.g. the mirror-rim fit) fix r")
        lay.addLayout(row_of(QLabel("Centre"), self.cx0, self.cy0, self.centre_btn))
        self.one_f_btn = QPushButton("Para from this F alone")
        self.one_f_btn.setToolTip("Refused: one F leaves a one-parameter family of para intrinsics")
        lay.addWidget(self.one_f_btn)
        form = QFormLayout()
        self.pr, self.px0, self.py0 = spin(0, 1e5), spin(0, 1e5), spin(0, 1e5)
        form.addRow("Para r, x0, y0", row_of(self.pr, self.px0, self.py0))
        self.kcx, self.kcy = spin(-1e5, 1e5), spin(-1e5, 1e5)
        form.addRow("Principal point", row_of(self.kcx, self.kcy))
        lay.addLayout(form)
        self.focal_btn = QPushButton("Transfer: perspective focal from the para camera")
        lay.addWidget(self.focal_btn)

    def para(self) -> tuple[float, float, float]:
        return self.pr.value(), self.px0.value(), self.py0.value()

    def principal(self) -> tuple[float, float]:
        return self.kcx.value(), self.kcy.value()

    def show_values(self, values: dict) -> None:
        """Fill the inputs named in ``values`` (``centre``, ``para``, ``principal``)."""
        targets = {"centre": (self.cx0, self.cy0), "para": (self.pr, self.px0, self.py0),
                   "principal": (self.kcx, self.kcy)}
        for key, spins in targets.items():
            for s, v in zip(spins, values.get(key, ())):
                s.setValue(v)

    def show_planes(self, counts: list[tuple[int, int]]) -> None:
        """The planes (label, number of pairs) to choose from, keeping the chosen one."""
        keep = self.plane_box.currentData()
        self.plane_box.blockSignals(True)
        self.plane_box.clear()
        for p, n in counts:
            self.plane_box.addItem(f"plane {p} ({n} pairs)", p)
        i = self.plane_box.findData(keep)
        self.plane_box.setCurrentIndex(i if i >= 0 else 0)
        self.plane_box.blockSignals(False)

    def enable_for(self, kinds: tuple[str, str]) -> None:
        """The para tools need a para view; the transfer a para and a perspective view."""
        has_para = "para" in kinds
        for w in (self.homog_btn, self.centre_btn, self.one_f_btn, self.plane_box, self.cx0,
                  self.cy0):
            w.setEnabled(has_para)
        self.focal_btn.setEnabled(set(kinds) == {"para", "persp"})
