"""The base of the simulated cameras (:mod:`core.sim.cameras`) and their small helpers.

:class:`SimCamera` gives every simulated camera its geometry attributes (``center``,
``axis_point``, ``axis_dir``; None unless the camera sets them) and projection by
search over its exact ray map: a start pixel from rays sampled every ~4 px, then
:func:`core.models.generic.search_project`. Frames: the model frame (target units);
a camera rotation's columns are its x, y, z axes in that frame.
"""
from __future__ import annotations

from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

from core.models.base import CameraModel, ModelError, as_points, normalize
from core.models.generic import search_project

# --- small geometry helpers -------------------------------------------------------------
def look_at(center, target, up=(0.0, -1.0, 0.0)) -> np.ndarray:
    """(3, 3) rotation whose columns are a camera's x, y, z axes in the model frame.

    The camera at ``center`` looks at ``target`` (its z axis); its image up (-y) is as
    close as possible to ``up`` (any perpendicular direction if ``up`` is along z).
    """
    z = normalize(np.asarray(target, float) - np.asarray(center, float))
    down = -normalize(np.asarray(up, float))
    y = down - (down @ z) * z
    if np.linalg.norm(y) < 1e-6:
        alt = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        y = alt - (alt @ z) * z
    y = normalize(y)
    return np.column_stack([np.cross(y, z), y, z])


def vec3(name: str, v) -> tuple[float, float, float]:
    a = np.asarray(v, float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ModelError(f"{name} must be 3 finite numbers, got {v!r}")
    return tuple(float(x) for x in a)


def rot9(name: str, v) -> tuple[float, ...]:
    a = np.asarray(v, float).reshape(-1)
    if a.shape != (9,) or not np.isfinite(a).all():
        raise ModelError(f"{name} must be a 3x3 rotation")
    R = a.reshape(3, 3)
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
        raise ModelError(f"{name} must be a proper rotation matrix")
    return tuple(float(x) for x in a)


def pixel_rays(pixels: np.ndarray, fx, fy, cx, cy) -> np.ndarray:
    """(N, 3) unit directions, camera frame, of an ideal pinhole."""
    return normalize(np.column_stack([(pixels[:, 0] - cx) / fx, (pixels[:, 1] - cy) / fy,
                                      np.ones(len(pixels))]))


def lines_kind(points: np.ndarray, tol: float = 1e-9):
    """Kind of a set of centres: ("central", c) / ("axial", (p, e)) / ("noncentral", None)."""
    c = points.mean(axis=0)
    dev = points - c
    if np.abs(dev).max() <= tol * max(1.0, np.abs(points).max()):
        return "central", c
    _, s, vt = np.linalg.svd(dev)
    if len(s) < 2 or s[1] <= tol * max(1.0, s[0]):
        return "axial", (c, vt[0])
    return "noncentral", None


class SimCamera(CameraModel):
    """Shared behaviour: geometry attributes, project-by-search over an exact ray map."""

    @property
    def center(self):
        return None

    @property
    def axis_point(self):
        return None

    @property
    def axis_dir(self):
        return None

    @cached_property
    def _lookup(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, cKDTree]:
        """Rays on a grid of pixels (every ~4 px) as start points for the search."""
        w, h = self.image_size
        step = max(2.0, min(w, h) / 120.0)
        uu, vv = np.meshgrid(np.arange(0.0, w - 0.5, step), np.arange(0.0, h - 0.5, step))
        px = np.column_stack([uu.ravel(), vv.ravel()])
        o, d = self.unproject(px)
        ok = np.isfinite(d).all(axis=1)
        return px[ok], o[ok], d[ok], cKDTree(d[ok])

    def _search_project(self, points: np.ndarray, k: int = 16) -> np.ndarray:
        X = as_points(points, 3, "points")
        px, o, d, tree = self._lookup
        start = np.full((len(X), 2), np.nan)
        fin = np.isfinite(X).all(axis=1)
        if fin.any() and len(px):
            Xf = X[fin]
            ref = o.mean(axis=0)
            kk = min(k, len(px))
            _, idx = tree.query(normalize(Xf - ref), k=kk)
            idx = idx.reshape(len(Xf), kk)
            err = np.linalg.norm(normalize(Xf[:, None, :] - o[idx]) - d[idx], axis=2)
            start[fin] = px[idx[np.arange(len(Xf)), np.argmin(err, axis=1)]]
        return search_project(self.unproject, X, start, tol=1e-9)
