"""Views of axial and non-central cameras, exact only at one chosen scene depth.

A non-central camera has no single viewpoint, so no image warp turns it into a
pinhole image of an arbitrary scene (docs/algorithms.md §9.6: "no exact correction exists").
What is possible: put a virtual camera at an approximate centre ``C`` (by default the
point nearest to all rays), choose the surface the scene is assumed to lie on, and
for each output pixel intersect its ray from ``C`` with that surface and project the
intersection point with the source model:

* ``surface="plane"``: the plane at distance ``depth`` in front of the virtual
  camera, perpendicular to its optical axis;
* ``surface="sphere"``: the sphere of radius ``depth`` around ``C``.

**The result is exact only for scene points on that surface**; points nearer or
farther are displaced in proportion to how far the camera is from central
(parallax between the true rays and rays through ``C``). Units of ``depth`` and
``C`` are those of the model frame (the target's units). Synopsis::

    table = depth_view_map(model, PinholeView.make((800, 600), fov=70),
                           depth=2000.0, surface="plane")
    img = table.apply(image)
    C = approximate_center(model)                  # (3,), model frame

For a central model the depth does not matter and the views equal
:func:`core.synth.perspective.perspective_map`.
"""
from __future__ import annotations

import math

import numpy as np

from core.models.base import CameraModel

from .maps import (DEFAULT_CACHE, DEFAULT_STEP, DEFAULT_TOL, MapCache, RemapTable, SynthError,
                   map_from_points, model_frame, nearest_point_to_rays)

SURFACES = ("plane", "sphere")

# what a GUI shows beside a view of an axial or non-central camera
EXACTNESS_NOTE = ("{kind} camera: this view is exact only for scene points on the {surface} "
                  "at depth {depth:g}; nearer and farther points are displaced (parallax)")


def approximate_center(model: CameraModel, samples: int = 33) -> np.ndarray:
    """(3,) model-frame point nearest (least squares) to the rays of a ``samples`` x
    ``samples`` pixel grid: the virtual viewpoint for a non-central model."""
    w, h = model.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, samples), np.linspace(0, h - 1, samples))
    o, d = model.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
    ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    if ok.sum() < 2:
        raise SynthError("the model has too few defined rays for an approximate centre")
    return nearest_point_to_rays(o[ok], d[ok])


def depth_view_map(model: CameraModel, view, depth: float, surface: str = "plane",
                   center=None, step: int | None = None,
                   cache: MapCache | None = DEFAULT_CACHE, tol: float = DEFAULT_TOL) -> RemapTable:
    """Remap table of ``view`` (a :class:`~core.synth.perspective.PinholeView` or
    :class:`~core.synth.panorama.PanoramaView`) of any model, for a scene on
    ``surface`` at ``depth`` (model units, > 0). Exact only at that depth (module
    docstring). center: (3,) virtual viewpoint in the model frame (default
    :func:`approximate_center`); the view's axes are those of
    :func:`core.synth.maps.camera_frame`, re-centred on ``center``. step, tol, cache:
    as for :func:`core.synth.perspective.perspective_map`."""
    if surface not in SURFACES:
        raise SynthError(f"unknown surface {surface!r}; use plane or sphere")
    depth = float(depth)
    if not (math.isfinite(depth) and depth > 0):
        raise SynthError(f"scene depth must be a positive distance, got {depth}")
    c = approximate_center(model) if center is None else np.asarray(center, float).reshape(3)
    key = ("depth", view, depth, surface, tuple(c.tolist()), step, tol)

    def build() -> RemapTable:
        _, Rc = model_frame(model)
        axis = np.array(view.R, float)[:, 2]

        def points(u, v):
            d = view.rays(u, v)
            if surface == "plane":
                with np.errstate(divide="ignore", invalid="ignore"):
                    lam = depth / (d @ axis)
                lam = np.where(lam > 0, lam, np.nan)
            else:
                lam = depth / np.linalg.norm(d, axis=1)
            return c + (d * lam[:, None]) @ Rc.T

        s = DEFAULT_STEP if step is None else int(step)
        return map_from_points(model, view.size, points, s, tol)

    return build() if cache is None else cache.get(model, key, build)

