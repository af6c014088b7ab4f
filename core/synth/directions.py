"""A direction → pixel lookup table of a central model: its ray field inverted on a grid.

Models without a closed-form ``project`` (generic models: a search over the
interpolated ray field, ~10–100 µs a point) would make every new view cost a
second or more. A :class:`DirectionTable` projects once, onto a regular grid of
directions, and later views read it by interpolation (≈ 1 µs a point)::

    table = direction_table(model)          # built once per model (cached)
    px = table.project(points)              # (N, 3) model frame -> (N, 2), NaN if unseen

Grid: the azimuthal equidistant projection around the camera's z axis
(:func:`core.synth.maps.camera_frame`): direction at angle θ from z and azimuth φ
sits at grid point ``c + k θ (cos φ, sin φ)``, with ``k`` chosen so that the
model's whole field of view (θ up to the largest angle of its rays) fits
``size`` x ``size`` nodes. The grid's source pixels are a remap table of that
virtual view (:func:`core.synth.maps.map_from_points`, to ``DEFAULT_TOL`` px);
between nodes Catmull–Rom interpolation (4 x 4 nodes). Where a needed node is
undefined but near the defined area (the rim of the field of view, where the grid
is left undefined for up to 2 node steps) the point is projected with the model's
own ``project``; elsewhere the answer is NaN, so the table never answers outside
what the model defines.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from core.models.base import CameraModel

from .maps import DEFAULT_CACHE, DEFAULT_STEP, MapCache, map_from_points, model_frame

TABLE_SIZE = 384


class DirectionTable:
    """Source pixel of each direction of a central model, on an equidistant grid.

    center (3,), R (3, 3): the model's camera frame; k: grid nodes per radian;
    map_x, map_y: (size, size) float64 source pixels, NaN where not imaged.
    """

    def __init__(self, model: CameraModel, size: int = TABLE_SIZE):
        self.model = model
        self.center, self.R = model_frame(model)
        w, h = model.image_size
        uu, vv = np.meshgrid(np.linspace(0, w - 1, 65), np.linspace(0, h - 1, 65))
        _, d = model.unproject(np.column_stack([uu.ravel(), vv.ravel()]))
        d = d[np.isfinite(d).all(axis=1)] @ self.R
        theta = float(np.arccos(np.clip(d[:, 2], -1, 1)).max()) if len(d) else math.pi / 2
        self.theta_max = min(math.pi, theta * 1.01 + 0.005)
        self.size = int(size)
        self.c = (self.size - 1) / 2.0
        self.k = (self.c - 3) / self.theta_max
        # no edge refinement: searches just outside the field of view are the slowest;
        # the rim band (up to 2 steps wide) is projected by the model at query time
        table = map_from_points(model, (self.size, self.size), self._points, DEFAULT_STEP,
                                edge=False)
        self.map_x = np.where(table.valid, table.map_x, np.nan).astype(float)
        self.map_y = np.where(table.valid, table.map_y, np.nan).astype(float)
        # grid cells in or near the defined area (the rim band is 2 steps wide)
        r = 4 * DEFAULT_STEP + 5
        self._near = cv2.dilate(table.valid.astype(np.uint8), np.ones((r, r), np.uint8)) > 0

    def _points(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        a, b = (u - self.c) / self.k, (v - self.c) / self.k
        th = np.hypot(a, b)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(th > 0, np.sin(th) / np.where(th > 0, th, 1.0), 1.0)
        d = np.column_stack([a * s, b * s, np.cos(th)])
        d[th >= math.pi] = np.nan
        return self.center + d @ self.R.T

    def project(self, points: np.ndarray) -> np.ndarray:
        """Source pixels (N, 2) of model-frame points (N, 3); NaN where not imaged."""
        X = (np.asarray(points, float) - self.center) @ self.R
        rho = np.hypot(X[:, 0], X[:, 1])
        th = np.arctan2(rho, X[:, 2])
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(rho > 0, self.k * th / np.where(rho > 0, rho, 1.0), 0.0)
        gu, gv = self.c + s * X[:, 0], self.c + s * X[:, 1]
        out = np.column_stack([_catmull_rom_at(self.map_x, gu, gv),
                               _catmull_rom_at(self.map_y, gu, gv)])
        miss = ~np.isfinite(out).all(axis=1) & np.isfinite(X).all(axis=1) & (th <= self.theta_max)
        iu = np.clip(np.nan_to_num(np.floor(gu), nan=0), 0, self.size - 1).astype(int)
        iv = np.clip(np.nan_to_num(np.floor(gv), nan=0), 0, self.size - 1).astype(int)
        miss &= self._near[iv, iu]
        if miss.any():
            out[miss] = self.model.project(np.asarray(points, float)[miss])
        return out


def _catmull_rom_at(grid: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Catmull–Rom interpolation of ``grid`` (H, W) at points (u, v) (N,), NaN outside
    or where a node of the 4 x 4 neighbourhood is NaN."""
    h, w = grid.shape
    ok = np.isfinite(u) & np.isfinite(v) & (u >= 1) & (u < w - 2) & (v >= 1) & (v < h - 2)
    out = np.full(len(u), np.nan)
    if not ok.any():
        return out
    uo, vo = u[ok], v[ok]
    iu, iv = np.floor(uo).astype(int), np.floor(vo).astype(int)
    wu, wv = _weights(uo - iu), _weights(vo - iv)
    acc = np.zeros(len(uo))
    for j in range(4):
        row = np.zeros(len(uo))
        for i in range(4):
            row += wu[:, i] * grid[iv + j - 1, iu + i - 1]
        acc += wv[:, j] * row
    out[ok] = acc
    return out


def _weights(t: np.ndarray) -> np.ndarray:
    t = t[:, None]
    return np.hstack([(-t ** 3 + 2 * t ** 2 - t) / 2, (3 * t ** 3 - 5 * t ** 2 + 2) / 2,
                      (-3 * t ** 3 + 4 * t ** 2 + t) / 2, (t ** 3 - t ** 2) / 2])


def direction_table(model: CameraModel, cache: MapCache | None = DEFAULT_CACHE,
                    size: int = TABLE_SIZE) -> DirectionTable:
    """The (cached) :class:`DirectionTable` of a central model."""
    if cache is None:
        return DirectionTable(model, size)
    return cache.get(model, ("directions", size), lambda: DirectionTable(model, size))

