"""Step 5 — Perspective views: the chosen model's virtual pinhole camera, live.

Field of view, yaw, pitch and roll sliders (and dragging inside the view) re-render
the view in a worker (only the newest request runs, so dragging never queues up);
beside it the source image with the view's footprint drawn on it.
"""
from __future__ import annotations

import math

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QComboBox, QFormLayout, QHBoxLayout, QLabel, QSlider, QSplitter,
                               QVBoxLayout, QWidget)

from app import corelink
from app.images import ImageCache
from app.jobs import LatestOnly
from app.steps.base import StepPage
from widgets.image_view import ImageCanvas
from widgets.look_view import LookView

LIVE_SIZE = (640, 480)
# Models that project by search (generic ones) first get a coarse preview while the
# sliders move, then the full view once they rest.
PREVIEW_SIZE, PREVIEW_STEP = (160, 120), 16


def footprint(table, samples: int = 64) -> np.ndarray:
    """(K, 2) source pixels along the border of a view's remap table (NaN off-image)."""
    mx, my, ok = table.map_x, table.map_y, table.valid
    h, w = mx.shape
    us = np.linspace(0, w - 1, samples).astype(int)
    vs = np.linspace(0, h - 1, samples).astype(int)
    border = ([(0, u) for u in us] + [(v, w - 1) for v in vs]
              + [(h - 1, u) for u in us[::-1]] + [(v, 0) for v in vs[::-1]])
    pts = np.array([(mx[v, u], my[v, u]) if ok[v, u] else (np.nan, np.nan) for v, u in border], float)
    return pts


def render(request):
    """Worker: (view image (H, W, 3) uint8, footprint (K, 2), valid fraction)."""
    model, image, fov, yaw, pitch, roll, size, step = request
    view = corelink.pinhole_view(size, fov, yaw, pitch, roll)
    preview = size == PREVIEW_SIZE and step == PREVIEW_STEP
    table = corelink.perspective_map(model, view, step, math.inf if preview else None)
    return table.apply(image), footprint(table), float(table.valid.mean())


class PerspectivePage(StepPage):
    key = "perspective"
    title = "Perspective views"

    def __init__(self, ctx, cache: ImageCache, parent=None):
        super().__init__(ctx, parent)
        self.cache = cache
        self.renderer = LatestOnly(render, self)
        self.renderer.done.connect(self._rendered)
        self.renderer.failed.connect(self._failed)
        self.last_request = None
        self.last_result = None
        self._refine = None
        self.shown_request = None
        lay = QVBoxLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        controls = QHBoxLayout()
        form = QFormLayout()
        self.image = QComboBox()
        form.addRow("Source image", self.image)
        controls.addLayout(form, 1)
        self.sliders: dict[str, QSlider] = {}
        self.values: dict[str, QLabel] = {}
        sl = QFormLayout()
        for key, label, lo, hi, val in (("fov", "Field of view", 10, 170, 90), ("yaw", "Yaw", -180, 180, 0),
                                        ("pitch", "Pitch", -89, 89, 0), ("roll", "Roll", -180, 180, 0)):
            s = QSlider(Qt.Orientation.Horizontal)
            s.setRange(lo, hi)
            s.setValue(val)
            s.setMinimumWidth(260)
            v = QLabel(f"{val}°")
            v.setMinimumWidth(44)
            row = QHBoxLayout()
            row.addWidget(s, 1)
            row.addWidget(v)
            sl.addRow(label, row)
            s.valueChanged.connect(self._slider_moved)
            self.sliders[key], self.values[key] = s, v
        controls.addLayout(sl, 2)
        lay.addLayout(controls)
        split = QSplitter()
        left = QWidget()
        ll = QVBoxLayout(left)
        ll.setContentsMargins(0, 0, 0, 0)
        self.view_title = QLabel()
        ll.addWidget(self.view_title)
        self.look = LookView()
        ll.addWidget(self.look, 1)
        split.addWidget(left)
        right = QWidget()
        rl = QVBoxLayout(right)
        rl.setContentsMargins(0, 0, 0, 0)
        rl.addWidget(QLabel("Source image with the view's footprint"))
        self.source = ImageCanvas()
        rl.addWidget(self.source, 1)
        split.addWidget(right)
        split.setSizes([700, 520])
        lay.addWidget(split, 1)
        hint = QLabel("Drag inside the view to look around; the wheel zooms (field of view).")
        hint.setObjectName("hint")
        lay.addWidget(hint)

        self.image.currentIndexChanged.connect(self._image_changed)
        self.look.dragged.connect(self._dragged)
        self.look.zoomed.connect(lambda steps: self.sliders["fov"].setValue(
            self.sliders["fov"].value() - 5 * steps))
        ctx.state.reset.connect(self.refresh)
        ctx.state.calibrations_changed.connect(self.refresh)
        ctx.state.chosen_changed.connect(lambda _n: self.refresh())
        ctx.state.matches_changed.connect(lambda i: self.refresh() if not i else None)
        self.refresh()

    def model(self):
        name, cal = self.ctx.state.chosen_calibration()
        return name, (cal.model if cal is not None else None)

    def refresh(self) -> None:
        st = self.ctx.state
        name, model = self.model()
        if model is None:
            self.show_empty("Calibrate first: run Pose chaining or the Model comparison, then choose "
                            "a model; its virtual perspective camera appears here.",
                            "Go to Model comparison", lambda: self.ctx.go_to("comparison"))
            return
        why = corelink.missing("core.synth", "perspective_map", "Perspective views")
        if why:
            self.show_empty(why)
            return
        try:
            corelink.require_central(model)
        except ValueError as e:
            self.show_empty(f"The model in use ({name}) cannot give a perspective view: {e}. "
                            "Choose a central model in Model comparison.",
                            "Go to Model comparison", lambda: self.ctx.go_to("comparison"))
            return
        self.show_content()
        keep = self.image.currentData()
        self.image.blockSignals(True)
        self.image.clear()
        for im in st.matches.images.values():
            if im.path:
                self.image.addItem(im.image_id, im.image_id)
        i = self.image.findData(keep)
        self.image.setCurrentIndex(i if i >= 0 else 0)
        self.image.blockSignals(False)
        self.view_title.setText(f"Virtual pinhole view of the {name} model")
        self._image_changed()

    def source_image(self):
        iid = self.image.currentData()
        ms = self.ctx.state.matches
        if iid is None or iid not in ms.images:
            return None
        return self.cache.get(ms[iid].path)

    def _image_changed(self) -> None:
        img = self.source_image()
        self.source.set_image(img)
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
        _name, model = self.model()
        img = self.source_image()
        if model is None or img is None or not self.showing_content():
            return
        a = self.angles()
        full = (model, img, a["fov"], a["yaw"], a["pitch"], a["roll"], LIVE_SIZE, None)
        self.last_request = full
        self.ctx.state.set_setting("perspective", a, dirty=False)
        if not corelink.projects_in_closed_form(model):
            self._refine = full
            self.renderer.submit(full[:6] + (PREVIEW_SIZE, PREVIEW_STEP))
        else:
            self._refine = None
            self.renderer.submit(full)

    def _rendered(self, request, result) -> None:
        preview = request[6] == PREVIEW_SIZE and request[7] == PREVIEW_STEP
        if preview:
            if not self.renderer.busy() and self._refine is not None:
                self.renderer.submit(self._refine)  # the sliders rest: the full view
                self._refine = None
        elif request is not self.last_request and self.renderer.busy():
            return  # a newer view is on its way
        view, fp, frac = result
        self.last_result = result
        self.shown_request = request
        self.look.set_image(view)
        _m, _img, fov, yaw, pitch, roll, _size, _step = request
        self.look.set_message(f"FOV {fov:.0f}° · yaw {yaw:.0f}° · pitch {pitch:.0f}° · roll {roll:.0f}°"
                              f" · {frac:.0%} of the view is imaged" + (" · refining…" if preview else ""))
        self.source.clear_lines()
        self.source.add_polyline(fp, rgb=(80, 170, 255), width=2.5)

    def _failed(self, message: str) -> None:
        self.look.set_image(None)
        self.look.set_message(f"cannot render this view: {message}")

    def up_to_date(self) -> bool:
        """The full-quality view of the current settings is on screen."""
        return self.shown_request is not None and self.shown_request is self.last_request

    def badge(self) -> str:
        name, _m = self.model()
        return f"{name}" if name else "no model yet"

    def gui_state(self) -> dict:
        return {"angles": self.angles(), "image": self.image.currentData()}

    def restore_gui_state(self, d: dict) -> None:
        i = self.image.findData(d.get("image"))
        if i >= 0:
            self.image.setCurrentIndex(i)
        if isinstance(d.get("angles"), dict):
            self.set_angles(**{k: v for k, v in d["angles"].items() if k in self.sliders})
