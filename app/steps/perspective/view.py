"""Step 5 — Perspective views: the chosen model's virtual pinhole camera, live.

Field of view, yaw, pitch and roll sliders (and dragging inside the view) ask the
:class:`PerspectivePresenter` for a new view, rendered in a worker; beside it the
source image with the view's footprint drawn on it. For an axial or non-central
model the page also has the scene's surface and depth, and says under the view that
it is exact only at that depth.
"""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QAbstractSpinBox, QComboBox, QDoubleSpinBox, QFormLayout,
                               QHBoxLayout, QLabel, QPushButton, QSlider, QSplitter, QVBoxLayout,
                               QWidget)

from app.images import ImageCache
from app.steps.base import StepPage, column, fill, row
from app.steps.perspective.presenter import (KIND_NAMES, LIVE_SIZE, PerspectivePresenter,
                                             exactness_note, unimaged_reason)
from widgets.image_view import ImageCanvas
from widgets.look_view import LookView

SURFACES = (("plane", "plane facing the view"), ("sphere", "sphere around the centre"))
SLIDERS = (("fov", "Field of view", 10, 170, 90), ("yaw", "Yaw", -180, 180, 0),
           ("pitch", "Pitch", -89, 89, 0), ("roll", "Roll", -180, 180, 0))


class PerspectivePage(StepPage):
    key = "perspective"
    title = "Perspective views"

    def __init__(self, ctx, cache: ImageCache, parent=None):
        super().__init__(ctx, parent)
        self.cache = cache
        self.presenter = p = PerspectivePresenter(ctx, self)
        self.image = QComboBox()
        form = QFormLayout()
        form.addRow("Source image", self.image)
        form.addRow(self._build_scene_row())
        controls = QHBoxLayout()
        controls.addLayout(form, 1)
        controls.addLayout(self._build_sliders(), 2)
        self.view_title = QLabel()
        self.view_title.setWordWrap(True)
        self.look = LookView()
        self.note = QLabel()
        self.note.setObjectName("note")
        self.note.setWordWrap(True)
        self.source = ImageCanvas()
        split = QSplitter()
        split.addWidget(column(self.view_title, (self.look, 1), self.note)[0])
        split.addWidget(column(QLabel("Source image with the view's footprint"), (self.source, 1))[0])
        split.setSizes([700, 520])
        hint = QLabel("Drag inside the view to look around; the wheel zooms (field of view).")
        hint.setObjectName("hint")
        fill(QVBoxLayout(self.content), controls, (split, 1), hint, margins=False)

        self.image.currentIndexChanged.connect(self._image_changed)
        self.surface.currentIndexChanged.connect(self.request)
        self.depth.valueChanged.connect(self.request)
        self.depth_reset.clicked.connect(lambda: self.depth.setValue(0.0))
        self.look.dragged.connect(self._dragged)
        self.look.zoomed.connect(lambda steps: self.sliders["fov"].setValue(
            self.sliders["fov"].value() - 5 * steps))
        p.rendered.connect(self._rendered)
        p.render_failed.connect(self._failed)
        ctx.state.reset.connect(self.refresh)
        ctx.state.calibrations_changed.connect(self.refresh)
        ctx.state.chosen_changed.connect(lambda _n: self.refresh())
        ctx.state.matches_changed.connect(lambda i: self.refresh() if not i else None)
        self.refresh()

    def _build_scene_row(self) -> QWidget:
        """Surface and depth of the scene (axial and non-central models only)."""
        self.surface = QComboBox()
        for key, label in SURFACES:
            self.surface.addItem(label, key)
        self.depth = QDoubleSpinBox()
        self.depth.setRange(0.0, 1e9)
        self.depth.setDecimals(3)
        self.depth.setStepType(QAbstractSpinBox.StepType.AdaptiveDecimalStepType)
        self.depth.setSpecialValueText("median target distance")
        self.depth.setKeyboardTracking(False)
        self.depth.setMinimumWidth(150)
        self.depth.setToolTip("Distance of the scene from the approximate centre, in target units; "
                              "0 picks the median distance of the calibration's targets")
        self.depth_reset = QPushButton("Median")
        self.depth_reset.setToolTip("The median distance of the calibration's targets")
        self.scene_row = QWidget()
        fill(QHBoxLayout(self.scene_row), QLabel("Scene on the"), self.surface, QLabel("at"),
             self.depth, QLabel("target units"), self.depth_reset, None, margins=False)
        return self.scene_row

    def _build_sliders(self) -> QFormLayout:
        self.sliders: dict[str, QSlider] = {}
        self.values: dict[str, QLabel] = {}
        sl = QFormLayout()
        for key, label, lo, hi, val in SLIDERS:
            s = QSlider(Qt.Orientation.Horizontal)
            s.setRange(lo, hi)
            s.setValue(val)
            s.setMinimumWidth(260)
            v = QLabel(f"{val}°")
            v.setMinimumWidth(44)
            sl.addRow(label, row((s, 1), v))
            s.valueChanged.connect(self._slider_moved)
            self.sliders[key], self.values[key] = s, v
        return sl

    def refresh(self) -> None:
        p = self.presenter
        name, model = p.model()
        if model is None:
            self.show_empty("Calibrate first: run Pose chaining or the Model comparison, then choose "
                            "a model; its virtual perspective camera appears here.",
                            "Go to Model comparison", lambda: self.ctx.go_to("comparison"))
            return
        why = p.why_no_view()
        if why:
            self.show_empty(f"The model in use ({name}) cannot give a perspective view: {why}. "
                            "Choose a central model in Model comparison.",
                            "Go to Model comparison", lambda: self.ctx.go_to("comparison"))
            return
        kind = p.kind()
        if p.new_model():  # back to the default depth
            self.depth.blockSignals(True)
            self.depth.setValue(0.0)
            self.depth.blockSignals(False)
        self.scene_row.setVisible(kind != "central")
        self.note.setVisible(kind != "central")
        self.note.setText(f"{KIND_NAMES.get(kind, kind)} camera: there is no single viewpoint, so "
                          "the view is exact only for a scene at the depth chosen above."
                          if kind != "central" else "")
        self.show_content()
        keep = self.image.currentData()
        self.image.blockSignals(True)
        self.image.clear()
        for iid in p.image_ids():
            self.image.addItem(iid, iid)
        i = self.image.findData(keep)
        self.image.setCurrentIndex(i if i >= 0 else 0)
        self.image.blockSignals(False)
        self.view_title.setText(f"Virtual pinhole view of the {name} model" if kind == "central" else
                                f"Virtual pinhole view of the {name} model "
                                f"({KIND_NAMES.get(kind, kind).lower()}) from its approximate centre")
        self._image_changed()

    def source_image(self):
        iid = self.image.currentData()
        ms = self.ctx.state.matches
        if iid is None or iid not in ms.images:
            return None
        return self.cache.get(ms[iid].path)

    def _image_changed(self) -> None:
        self.source.set_image(self.source_image())
        self.request()

    def angles(self) -> dict:
        return {k: float(s.value()) for k, s in self.sliders.items()}

    def set_angles(self, **values) -> None:
        for k, v in values.items():
            self.sliders[k].setValue(int(round(v)))

    def _slider_moved(self) -> None:
        for k, s in self.sliders.items():
            self.values[k].setText(f"{s.value()}°")
        self.request()

    def _dragged(self, dx: float, dy: float) -> None:
        fov = self.sliders["fov"].value()
        vfov = fov * LIVE_SIZE[1] / LIVE_SIZE[0]
        yaw = self.sliders["yaw"].value() - dx * fov
        if yaw > 180:
            yaw -= 360
        if yaw < -180:
            yaw += 360
        self.sliders["yaw"].setValue(int(round(yaw)))
        self.sliders["pitch"].setValue(int(round(self.sliders["pitch"].value() + dy * vfov)))

    def request(self) -> None:
        img = self.source_image()
        if self.presenter.model()[1] is None or img is None or not self.showing_content():
            return
        self.presenter.request(img, self.angles(), self.surface.currentData(), self.depth.value())

    def _rendered(self, request, result) -> None:
        view, fp, frac, scene = result
        self.look.set_image(view)
        r = request
        where = ""
        if scene is not None:
            surface, depth = scene
            if self.depth.value() == 0.0 and request.model is self.presenter.scene_model:
                self.depth.blockSignals(True)  # show the default depth the view was made for
                self.depth.setValue(depth)
                self.depth.blockSignals(False)
            self.note.setText(exactness_note(getattr(r.model, "kind", "noncentral"), surface, depth))
            where = f" · {surface} at {depth:g}"
        self.look.set_message(f"FOV {r.fov:.0f}° · yaw {r.yaw:.0f}° · pitch {r.pitch:.0f}° · "
                              f"roll {r.roll:.0f}°{where} · {frac:.0%} of the view is imaged"
                              + (f" (hatched: {unimaged_reason(r.model)})" if frac < 1 else "")
                              + (" · refining…" if r.is_preview() else ""))
        self.source.clear_lines()
        self.source.add_polyline(fp, rgb=(80, 170, 255), width=2.5)

    def _failed(self, message: str) -> None:
        self.look.set_image(None)
        self.look.set_message(f"cannot render this view: {message}")

    def badge(self) -> str:
        return self.presenter.badge()

    def gui_state(self) -> dict:
        return {"angles": self.angles(), "image": self.image.currentData(),
                "surface": self.surface.currentData(), "depth": self.depth.value()}

    def restore_gui_state(self, d: dict) -> None:
        i = self.image.findData(d.get("image"))
        if i >= 0:
            self.image.setCurrentIndex(i)
        if isinstance(d.get("angles"), dict):
            self.set_angles(**{k: v for k, v in d["angles"].items() if k in self.sliders})
        i = self.surface.findData(d.get("surface"))
        if i >= 0:
            self.surface.setCurrentIndex(i)
        if isinstance(d.get("depth"), (int, float)) and d["depth"] >= 0:
            self.depth.setValue(float(d["depth"]))
