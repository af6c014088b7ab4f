"""Perspective views, the state and the calls: the chosen model's virtual pinhole
view, rendered in a worker through ``core.synth`` (only the newest request runs, so a
dragged slider never queues up); a model that projects by search (an axial or
non-central generic model) first gets a coarse preview, then the full view once the
sliders rest. A central generic model (an inverse table) first gets the full-size view
from a map interpolated to ``INTERACTIVE_TOL`` px, then the map refined to
``core.synth``'s default tolerance once the sliders rest, projecting only the nodes the
first map did not (the maps of a view share them in ``core.synth``'s cache): its ray
field, interpolated between sparse corners, is smooth only in C1, and refining the map
where the interpolant bends is most of a view's cost. Parametric models render the
full view at once.

An axial or non-central model has no single viewpoint: its view is synthesised from
an approximate centre for a scene on a chosen plane or sphere at a chosen distance
(default: the median distance of the calibration's targets from that centre).

    p = PerspectivePresenter(ctx)
    p.rendered.connect(show)             # show(request, (view, footprint, fraction, scene))
    p.request(image, {"fov": 90, "yaw": 0, "pitch": 0, "roll": 0}, "plane", 0.0)
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.jobs import LatestOnly
from core.models import GenericModel, ParametricModel
from core.synth import (EXACTNESS_NOTE, PinholeView, SynthError, approximate_center, mark_unimaged,
                        depth_view_map, perspective_map)
from core.synth.perspective import require_central

LIVE_SIZE = (640, 480)
PREVIEW_SIZE, PREVIEW_STEP = (160, 120), 16
# px: estimated interpolation error of a central generic model's map while the sliders
# move: 1 px refines only where the map jumps and at the edge of the field of view, at
# half the cost of 0.1 px (measured on the fisheye demo's 10- and 24-image generic-central
# calibrations: p99 0.14–0.20 px from the exact map, 0.09–0.15 px at 0.1 px: most of the
# error is below what 0.1 px refines; tests/app/test_presenter_perspective.py holds it to
# 0.3 px); the full-quality map that follows reuses its projected nodes
INTERACTIVE_TOL = 1.0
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
    tol: float | None = None   # the map's interpolation tolerance (px), None: the default

    def is_preview(self) -> bool:
        """A quick view that a full-quality one follows."""
        return self.tol is not None


def renders_at_once(model) -> bool:
    """The model's full view is quick (closed-form or inverse-table projection)."""
    return isinstance(model, ParametricModel) or (isinstance(model, GenericModel)
                                                  and model.kind == "central")


def quick_request(full: ViewRequest) -> ViewRequest | None:
    """The quick view shown before ``full`` while the sliders move (None: ``full`` at
    once): a coarse preview for a model that projects by search, the full size to
    ``INTERACTIVE_TOL`` for a central generic model."""
    if isinstance(full.model, ParametricModel):
        return None
    if renders_at_once(full.model):
        return full._replace(tol=INTERACTIVE_TOL)
    return full._replace(size=PREVIEW_SIZE, step=PREVIEW_STEP, tol=math.inf)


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
    return np.array([(mx[v, u], my[v, u]) if ok[v, u] else (np.nan, np.nan) for v, u in border], float)


def render(request: ViewRequest):
    """Worker: (view image (H, W, 3) uint8, the part not imaged hatched, footprint
    (K, 2), imaged fraction, scene):
    scene is None for a central model, else the (surface, depth) the view is exact for."""
    r = request
    view = PinholeView.make(r.size, fov=r.fov, yaw=r.yaw, pitch=r.pitch, roll=r.roll)
    tol = {} if r.tol is None else {"tol": r.tol}
    if r.scene is None:
        table, scene = perspective_map(r.model, view, r.step, **tol), None
    else:
        surface, depth, targets = r.scene
        center = approximate_center(r.model)
        if depth is None:
            depth = default_depth(r.model, center, targets)
        table = depth_view_map(r.model, view, depth, surface, center, r.step, **tol)
        scene = (surface, float(depth))
    # the part the model does not image is hatched, not black (it is no dark scenery)
    return (mark_unimaged(table.apply(r.image), table.valid), footprint(table),
            float(table.valid.mean()), scene)


def unimaged_reason(model) -> str:
    """Why part of a view of ``model`` is not imaged: the words under the view."""
    if isinstance(model, ParametricModel):
        return "off the source image"
    return "not calibrated, no grid seen there"


def exactness_note(kind: str, surface: str, depth: float) -> str:
    """The sentence under a non-central view: exact only for that scene."""
    return EXACTNESS_NOTE.format(kind=KIND_NAMES.get(kind, kind), surface=surface, depth=depth) + "."


class PerspectivePresenter(QObject):
    """Signals: ``rendered(request, result)`` — a view to show (see :func:`render`);
    ``render_failed(message)``."""

    rendered = Signal(object, object)
    render_failed = Signal(str)

    def __init__(self, ctx, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        self.renderer = LatestOnly(render, self)
        self.renderer.done.connect(self._rendered)
        self.renderer.failed.connect(self.render_failed)
        self.last_request: ViewRequest | None = None
        self.last_result = None
        self.shown_request: ViewRequest | None = None
        self.scene_model = None  # the model the scene depth was chosen for
        self._refine: ViewRequest | None = None

    def model(self):
        """(name, CameraModel) in use, (None, None) before any calibration."""
        name, cal = self.ctx.state.chosen_calibration()
        return name, (cal.model if cal is not None else None)

    def kind(self) -> str:
        """central, axial or noncentral: the chosen model's kind."""
        return getattr(self.model()[1], "kind", "central")

    def why_no_view(self) -> str:
        """"" when the model in use can give a view, else the core's reason."""
        _name, model = self.model()
        if self.kind() != "central":
            return ""
        try:
            require_central(model)
        except SynthError as e:
            return str(e)
        return ""

    def new_model(self) -> bool:
        """True once for each model newly in use (its scene depth goes back to the default)."""
        _name, model = self.model()
        if model is self.scene_model:
            return False
        self.scene_model = model
        return True

    def image_ids(self) -> list[str]:
        return [im.image_id for im in self.ctx.state.matches.images.values() if im.path]

    def scene(self, surface: str, depth: float) -> tuple | None:
        """None for a central model, else the request's (surface, depth or None for the
        default, targets)."""
        if self.kind() == "central":
            return None
        _name, cal = self.ctx.state.chosen_calibration()
        return surface, depth if depth > 0 else None, target_centres(cal, self.ctx.state.matches)

    def request(self, image, angles: dict, surface: str, depth: float) -> None:
        """Render the view of ``angles`` (degrees: fov, yaw, pitch, roll) of ``image``."""
        _name, model = self.model()
        full = ViewRequest(model, image, angles["fov"], angles["yaw"], angles["pitch"],
                           angles["roll"], LIVE_SIZE, None, self.scene(surface, depth))
        self.last_request = full
        self.ctx.state.set_setting("perspective", dict(angles), dirty=False)
        quick = quick_request(full)
        self._refine = None if quick is None else full
        self.renderer.submit(full if quick is None else quick)

    def _rendered(self, request: ViewRequest, result) -> None:
        if request.is_preview():
            if not self.renderer.busy() and self._refine is not None:
                self.renderer.submit(self._refine)  # the sliders rest: the full view
                self._refine = None
        elif request is not self.last_request and self.renderer.busy():
            return  # a newer view is on its way
        self.last_result = result
        self.shown_request = request
        self.rendered.emit(request, result)

    def up_to_date(self) -> bool:
        """The full-quality view of the current settings is on screen."""
        return self.shown_request is not None and self.shown_request is self.last_request

    def badge(self) -> str:
        name, _m = self.model()
        return f"{name}" if name else "no model yet"
