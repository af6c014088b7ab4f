"""The coverage map panel shared by Images & target, Detection review and Calibration
diagnostics: detections per cell over the whole sensor, the model's calibrated area
outlined, and the warning when no detection reaches an image corner."""
from __future__ import annotations

import numpy as np
from PySide6.QtWidgets import QDoubleSpinBox, QLabel, QVBoxLayout, QWidget

from app.steps.base import fill, row
from app.steps.coverage import CoverageView
from widgets.image_map import ImageMap

CORNER_HINT = ("add views with the board in the image corners: a model fitted without them "
               "extrapolates there")


class CoveragePanel(QWidget):
    """A cell-size box over an :class:`ImageMap`; ``show_coverage`` draws a CoverageView."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.map = ImageMap("detections over the sensor", cmap="viridis")
        self.cell = QDoubleSpinBox()
        self.cell.setRange(10, 400)
        self.cell.setDecimals(0)
        self.cell.setSingleStep(10)
        self.cell.setValue(40)
        self.cell.setSuffix(" px cells")
        fill(QVBoxLayout(self), row(QLabel("counted in"), self.cell, None), (self.map, 1),
             margins=False)

    def show_coverage(self, got: CoverageView | None) -> None:
        m = self.map
        m.clear()
        if got is None:
            m.set_title("no detections yet")
            return
        c = got.coverage
        m.set_sensor(got.image_size)
        counts = c.counts.astype(float)
        counts[counts == 0] = np.nan
        m.set_map(counts, c.grid.u_edges, c.grid.v_edges, "detections per cell")
        m.add_points(got.pixels, rgb=(255, 255, 255), size=2.5)
        title = (f"{int(c.counts.sum())} detections (dots); {100 * c.covered:.0f} % of the "
                 f"{self.cell.value():g} px cells observed")
        if got.outline is not None:
            frac, lines = got.outline
            for ln in lines:
                m.add_outline(ln, rgb=(255, 90, 60), width=2)
            title += f"; red line: the calibrated area ({100 * frac:.0f} % of the image)"
        m.set_title(title)
        m.set_note(f"⚠ {c.warning} — {CORNER_HINT}" if c.warning else None)
