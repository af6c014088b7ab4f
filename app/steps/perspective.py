"""Step 5 — Perspective views: the chosen model's virtual pinhole camera, live.

Field of view, yaw, pitch and roll sliders (and dragging inside the view) re-render
the view in a worker (only the newest request runs, so dragging never queues up);
beside it the source image with the view's footprint drawn on it.

An axial or non-central model has no single viewpoint: its view is synthesised from
an approximate centre for a scene on a chosen plane or sphere at a chosen distance
(default: the median distance of the calibration's targets from that centre), and
the page says under the view that it is exact only at that depth.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QAbstractSpinBox, QComboBox, QDoubleSpinBox, QFormLayout,
                               QHBoxLayout, QLabel, QPushButton, QSlider, QSplitter, QVBoxLayout,
                               QWidget)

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
SURFACES = (("plane", "plane facing the view"), ("sphere", "sphere around the centre"))
KIND_NAMES = {"axial": "Axial", "noncentral": "Non-central"}


class ViewRequest(NamedTuple):
    """One view to render. scene: None for a central model, else (surface, depth or
    None for the default, targets (K, 3) model-frame centres of the calibration's
    posed targets)."""

    model: object
    image: np.ndarray
    fov: float
    yaw: float
    pitch: float
    roll: float
    size: tuple
    step: int | None
    scene: tuple | None = None


def target_centres(calibration, matches) -> np.ndarray:
    """(K, 3) model-frame centre of each posed target of ``calibration`` (the target's
    origin when its points are not in ``matches``)."""
    out = []
    for k, iid in enumerate(calibration.image_ids):
        im = matches.images.get(iid)
        c = im.points.mean(axis=0) if im is not None and len(im.points) else np.zeros(3)
        out.append(np.asarray(calibration.R[k], float) @ c + np.asarray(calibration.t[k], float))
    return np.array(out, float).reshape(-1, 3)


def default_depth(model, center: np.ndarray, targets: np.ndarray) -> float:
    """Scene distance (target units) for a non-central view: the median distance of
    the targets (K, 3) from ``center`` (3,); without targets, 100 times the RMS
    distance of the model's ray origins from the centre (1 when that is 0)."""
    r = np.linalg.norm(np.asarray(targets, float).reshape(-1, 3) - center, axis=1)
    r = r[np.isfinite(r) & (r > 0)]
    if len(r):
        return float(np.median(r))
    w, h = model.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, 9), np.linspace(0, h - 1, 9))
    o, _d = model.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
    s = np.linalg.norm(o - center, axis=1)
    s = s[np.isfinite(s)]
    spread = float(np.sqrt(np.mean(s ** 2))) if len(s) else 0.0
    return 100.0 * spread if spread > 0 else 1.0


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


def render(request: ViewRequest):
    """Worker: (view image (H, W, 3) uint8, footprint (K, 2), valid fraction, scene):
    scene is None for a central model, else the (surface, depth) the view is exact for."""
    r = request
    view = corelink.pinhole_view(r.size, r.fov, r.yaw, r.pitch, r.roll)
    tol = math.inf if (r.size == PREVIEW_SIZE and r.step == PREVIEW_STEP) else None
    if r.scene is None:
        table, scene = corelink.perspective_map(r.model, view, r.step, tol), None
    else:
        surface, depth, targets = r.scene
        center = corelink.approximate_center(r.model)
        if depth is None:
            depth = default_depth(r.model, center, targets)
        table = corelink.depth_view_map(r.model, view, depth, surface, center, r.step, tol)
        scene = (surface, float(depth))
    return table.apply(r.image), footprint(table), float(table.valid.mean()), scene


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
        self._scene_model = None  # the model the scene depth was chosen for
        lay = QVBoxLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        controls = QHBoxLayout()
        form = QFormLayout()
        self.image = QComboBox()
        form.addRow("Source image", self.image)
        self.scene_row = QWidget()
        sr = QHBoxLayout(self.scene_row)
        sr.setContentsMargins(0, 0, 0, 0)
        sr.addWidget(QLabel("Scene on the"))
        self.surface = QComboBox()
        for key, label in SURFACES:
            self.surface.addItem(label, key)
        sr.addWidget(self.surface)
        sr.addWidget(QLabel("at"))
        self.depth = QDoubleSpinBox()
        self.depth.setRange(0.0, 1e9)
        self.depth.setDecimals(3)
        self.depth.setStepType(QAbstractSpinBox.StepType.AdaptiveDecimalStepType)
        self.depth.setSpecialValueText("median target distance")
        self.depth.setKeyboardTracking(False)
        self.depth.setMinimumWidth(150)
        self.depth.setToolTip("Distance of the scene from the approximate centre, in target units; "
                              "0 picks the median distance of the calibration's targets")
        sr.addWidget(self.depth)
        sr.addWidget(QLabel("target units"))
        self.depth_reset = QPushButton("Median")
        self.depth_reset.setToolTip("The median distance of the calibration's targets")
        sr.addWidget(self.depth_reset)
        sr.addStretch(1)
        form.addRow(self.scene_row)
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
        self.view_title.setWordWrap(True)
        ll.addWidget(self.view_title)
        self.look = LookView()
        ll.addWidget(self.look, 1)
        self.note = QLabel()
        self.note.setObjectName("note")
        self.note.setWordWrap(True)
        ll.addWidget(self.note)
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
        self.surface.currentIndexChanged.connect(self.request)
        self.depth.valueChanged.connect(self.request)
        self.depth_reset.clicked.connect(lambda: self.depth.setValue(0.0))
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

    def kind(self) -> str:
        """central, axial or noncentral: the chosen model's kind."""
        _name, model = self.model()
        return getattr(model, "kind", "central")

    def scene(self) -> tuple | None:
        """None for a central model, else the request's (surface, depth or None, targets)."""
        if self.kind() == "central":
            return None
        _name, cal = self.ctx.state.chosen_calibration()
        depth = self.depth.value()
        return (self.surface.currentData(), depth if depth > 0 else None,
                target_centres(cal, self.ctx.state.matches))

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
        kind = self.kind()
        if kind == "central":
            try:
                corelink.require_central(model)
            except ValueError as e:
                self.show_empty(f"The model in use ({name}) cannot give a perspective view: {e}. "
                                "Choose a central model in Model comparison.",
                                "Go to Model comparison", lambda: self.ctx.go_to("comparison"))
                return
        else:
            why = corelink.missing("core.synth.noncentral", "depth_view_map",
                                   "Views of non-central cameras")
            if why:
                self.show_empty(why)
                return
        if model is not self._scene_model:  # a new model: back to the default depth
            self._scene_model = model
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
        for im in st.matches.images.values():
            if im.path:
                self.image.addItem(im.image_id, im.image_id)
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
        full = ViewRequest(model, img, a["fov"], a["yaw"], a["pitch"], a["roll"], LIVE_SIZE, None,
                           self.scene())
        self.last_request = full
        self.ctx.state.set_setting("perspective", a, dirty=False)
        if not corelink.projects_in_closed_form(model):
            self._refine = full
            self.renderer.submit(full._replace(size=PREVIEW_SIZE, step=PREVIEW_STEP))
        else:
            self._refine = None
            self.renderer.submit(full)

    def _rendered(self, request, result) -> None:
        preview = request.size == PREVIEW_SIZE and request.step == PREVIEW_STEP
        if preview:
            if not self.renderer.busy() and self._refine is not None:
                self.renderer.submit(self._refine)  # the sliders rest: the full view
                self._refine = None
        elif request is not self.last_request and self.renderer.busy():
            return  # a newer view is on its way
        view, fp, frac, scene = result
        self.last_result = result
        self.shown_request = request
        self.look.set_image(view)
        r = request
        where = ""
        if scene is not None:
            surface, depth = scene
            if self.depth.value() == 0.0 and request.model is self._scene_model:
                self.depth.blockSignals(True)  # show the default depth the view was made for
                self.depth.setValue(depth)
                self.depth.blockSignals(False)
            kind = getattr(r.model, "kind", "noncentral")
            self.note.setText(corelink.exactness_note(KIND_NAMES.get(kind, kind), surface, depth) + ".")
            where = f" · {surface} at {depth:g}"
        self.look.set_message(f"FOV {r.fov:.0f}° · yaw {r.yaw:.0f}° · pitch {r.pitch:.0f}° · "
                              f"roll {r.roll:.0f}°{where} · {frac:.0%} of the view is imaged"
                              + (" · refining…" if preview else ""))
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
