"""Virtual pinhole views of a central camera (docs/algorithms.md §3.5; distortion correction: §9.6).

A virtual pinhole camera at the model's optical centre, with chosen size, field of
view (or focal length) and orientation, sees the scene along rays; each output
pixel's ray is projected into the source image with the model's ``project``, giving
a dense lookup table that ``cv2.remap`` applies::

    view = PinholeView.make((1280, 720), fov=90, yaw=30)          # degrees
    view = PinholeView.make((1280, 720), fov=90, look_at=(900, 400), model=model)
    table = perspective_map(model, view)                          # cached RemapTable
    out = table.apply(image, interpolation="bicubic")             # same dtype/channels
    out = undistort_image(model, image, view)                     # the two steps at once

Frames: the view's camera frame is x right, y down, z forward. Its orientation
``R`` (3, 3) maps view coordinates into the model's camera frame
(:func:`core.synth.maps.camera_frame`: identity for parametric models):
``R = R_y(yaw) R_x(pitch) R_z(roll)``. Positive yaw turns the view toward +x
(right), positive pitch toward -y (up), positive roll turns the view's x axis
toward its y axis (the picture rotates anticlockwise on screen).

Only central models have a single viewpoint; for axial and non-central models
use :mod:`core.synth.noncentral`, which needs a scene depth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import numpy as np

from core.models.base import CameraModel, ParametricModel
from core.models.generic import GenericModel

from .directions import direction_table
from .maps import (DEFAULT_CACHE, DEFAULT_STEP, DEFAULT_TOL, MapCache, RemapTable, SynthError,
                   map_from_points, model_frame)

# px: a generic model's Gauss–Newton projection stops after a step this short in views
# (the next would be ~ its square over the map's scale of variation: < 1e-3 px even on
# a 200° fisheye's rim, typically ~1e-5 px; the maps' DEFAULT_TOL is 1e-2 px)
VIEW_STEP_DONE = 0.05
# px: where a generic model's inverse table is known to be this close, its value is taken
VIEW_TABLE_TOL = 1e-3


def rotation_ypr(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """(3, 3) ``R_y(yaw) R_x(pitch) R_z(roll)``; angles in degrees, conventions above."""
    a, b, c = (math.radians(x) for x in (yaw, pitch, roll))
    Ry = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(b), -math.sin(b)], [0, math.sin(b), math.cos(b)]])
    Rz = np.array([[math.cos(c), -math.sin(c), 0], [math.sin(c), math.cos(c), 0], [0, 0, 1]])
    return Ry @ Rx @ Rz


def look_at_angles(direction: np.ndarray) -> tuple[float, float]:
    """(yaw, pitch) in degrees that turn the view axis onto ``direction`` (3,), camera frame."""
    d = np.asarray(direction, float)
    return (math.degrees(math.atan2(d[0], d[2])),
            math.degrees(math.atan2(-d[1], math.hypot(d[0], d[2]))))


@dataclass(frozen=True)
class PinholeView:
    """A virtual pinhole camera (no distortion, zero skew).

    size: (W, H) output pixels; fx, fy, cx, cy: intrinsics in output pixels;
    R: 3x3 nested tuple, view frame -> model camera frame. Hashable (a cache key).
    """

    size: tuple[int, int]
    fx: float
    fy: float
    cx: float
    cy: float
    R: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    @classmethod
    def make(cls, size, fov: float | None = None, focal: float | None = None,
             yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0,
             look_at: tuple[float, float] | None = None,
             model: CameraModel | None = None) -> "PinholeView":
        """A view of ``size = (W, H)`` with horizontal field of view ``fov`` (degrees,
        0 < fov < 180) or focal length ``focal`` (output pixels), principal point at
        the image centre, orientation from yaw/pitch/roll (degrees) or from
        ``look_at`` = a source pixel (u, v) of ``model`` to centre the view on (roll
        still applies; yaw and pitch are then ignored)."""
        w, h = _size(size)
        if (fov is None) == (focal is None):
            raise SynthError("give exactly one of fov (degrees) and focal (pixels)")
        if fov is not None:
            if not 0 < float(fov) < 180:
                raise SynthError(f"a pinhole field of view must be in (0, 180) degrees, got {fov}")
            focal = (w / 2.0) / math.tan(math.radians(float(fov)) / 2.0)
        if not (math.isfinite(float(focal)) and float(focal) > 0):
            raise SynthError(f"focal length must be positive, got {focal}")
        if look_at is not None:
            if model is None:
                raise SynthError("look_at needs the source model")
            yaw, pitch = look_at_angles(pixel_direction(model, look_at))
        R = rotation_ypr(yaw, pitch, roll)
        return cls((w, h), float(focal), float(focal), (w - 1) / 2.0, (h - 1) / 2.0,
                   tuple(tuple(float(x) for x in row) for row in R))

    @property
    def K(self) -> np.ndarray:
        """(3, 3) camera matrix of the view."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def rotation(self) -> np.ndarray:
        return np.array(self.R, float)

    @property
    def fov(self) -> tuple[float, float]:
        """(horizontal, vertical) field of view in degrees."""
        w, h = self.size
        return (math.degrees(2 * math.atan(w / 2 / self.fx)),
                math.degrees(2 * math.atan(h / 2 / self.fy)))

    def rays(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Directions (N, 3) of output pixels (N,), (N,) in the model's camera frame,
        scaled so that their view-frame z is 1 (a point at view depth 1)."""
        x = np.column_stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones(len(u))])
        return x @ self.rotation.T

    def project(self, points: np.ndarray) -> np.ndarray:
        """Output pixels (N, 2) of points (N, 3) in the model's camera frame (NaN behind)."""
        X = np.asarray(points, float) @ self.rotation
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(X[:, 2] > 0, X[:, 2], np.nan)
            return np.column_stack([self.fx * X[:, 0] / z + self.cx,
                                    self.fy * X[:, 1] / z + self.cy])


def _size(size) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in size)
    except (TypeError, ValueError):
        raise SynthError(f"size must be (width, height), got {size!r}") from None
    if w <= 0 or h <= 0:
        raise SynthError(f"size must be positive, got {size!r}")
    return w, h


def pixel_direction(model: CameraModel, pixel) -> np.ndarray:
    """Unit direction (3,) in the model's camera frame of source pixel (u, v)."""
    _, d = model.unproject(np.asarray(pixel, float).reshape(1, 2))
    if not np.isfinite(d).all():
        raise SynthError(f"pixel {tuple(pixel)} has no ray in this model")
    _, Rc = model_frame(model)
    return Rc.T @ d[0]


def require_central(model: CameraModel) -> None:
    if model.kind != "central":
        raise SynthError(f"the model is {model.kind}: a perspective view needs one viewpoint; "
                         "synthesise it for a chosen scene depth (core.synth.noncentral)")


def direction_map(model: CameraModel, size, directions_fn, step: int | None = None,
                  tol: float = DEFAULT_TOL, nodes: dict | None = None) -> RemapTable:
    """Remap table of any central view given by ``directions_fn(u, v) -> (N, 3)``
    (directions in the model's camera frame, any length) of output pixels. Parametric
    models project in closed form and generic models by their inverse table
    (:mod:`core.models._inverse`); other models are looked up in their (cached)
    :class:`~core.synth.directions.DirectionTable`. nodes: the projected nodes of
    this view's earlier maps (:func:`core.synth.maps.map_from_points`)."""
    require_central(model)
    center, Rc = model_frame(model)
    step = DEFAULT_STEP if step is None else int(step)
    inside = None
    if isinstance(model, GenericModel):
        project = partial(model.project, step_done=VIEW_STEP_DONE, fallback=False,
                          table_tol=VIEW_TABLE_TOL)
        inside = model.in_area_fast
    else:
        project = None if isinstance(model, ParametricModel) else direction_table(model).project
    return map_from_points(model, size, lambda u, v: center + directions_fn(u, v) @ Rc.T,
                           step, tol, project, inside=inside, nodes=nodes)


def perspective_map(model: CameraModel, view: PinholeView, step: int | None = None,
                    cache: MapCache | None = DEFAULT_CACHE, tol: float = DEFAULT_TOL) -> RemapTable:
    """Remap table of a pinhole ``view`` of a central ``model``, cached by
    (model, view, step, tol); ``step`` and ``tol`` as in
    :func:`core.synth.maps.map_from_points` (step None: ``DEFAULT_STEP``).

    For a quicker preview while a slider moves on a large output:
    ``step=32, tol=math.inf``, then the default on release. With a cache, the maps of
    one view at several tolerances share their projected nodes (a finer map after a
    coarser one projects only the nodes it adds).
    """
    if cache is None:
        return direction_map(model, view.size, view.rays, step, tol)
    if isinstance(model, ParametricModel):
        nodes = None          # closed-form projection: nodes cost less than keeping them
    else:
        nodes = cache.get(model, ("pinhole nodes", view, step), dict)
    return cache.get(model, ("pinhole", view, step, tol),
                     lambda: direction_map(model, view.size, view.rays, step, tol, nodes))


def undistort_image(model: CameraModel, image: np.ndarray, view: PinholeView,
                    interpolation: str = "bilinear", border: str = "constant",
                    border_value: float = 0, step: int | None = None) -> np.ndarray:
    """The pinhole ``view`` of ``image`` (taken by central ``model``): (H, W[, C]), same dtype."""
    return perspective_map(model, view, step).apply(image, interpolation, border, border_value)
