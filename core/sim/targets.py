"""Simulated calibration targets: planar grids, 3D box targets, random point clouds.

    ids, points = planar_grid(9, 6, 1.0)        # (54,), (54, 3): chessboard inner corners
    ids, points = box_target(6, 5, 1.0, planes=3)
    ids, points = random_3d_points(200, extent=10.0, seed=0)

Point ids are 0..N-1 in the order of the points. Coordinates are in target units.
"""
from __future__ import annotations

import numpy as np


def planar_grid(cols: int, rows: int, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """Inner corners of a chessboard (OpenCV order): ids (N,) int64 and points (N, 3).

    Point ``id = r * cols + c`` is at ``(c * pitch, r * pitch, 0)``, N = cols * rows;
    the printed face looks toward +z.
    """
    cols, rows, pitch = int(cols), int(rows), float(pitch)
    if cols < 2 or rows < 2:
        raise ValueError(f"a grid needs at least 2x2 points, got {cols}x{rows}")
    if not (np.isfinite(pitch) and pitch > 0):
        raise ValueError(f"grid pitch must be positive, got {pitch}")
    c, r = np.meshgrid(np.arange(cols), np.arange(rows))
    pts = np.column_stack([c.ravel() * pitch, r.ravel() * pitch, np.zeros(c.size)])
    return np.arange(len(pts), dtype=np.int64), pts


def box_target(cols: int = 6, rows: int = 6, pitch: float = 1.0,
               planes: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """A 3D target: grids on two or three faces of a box corner.

    The corner is at the origin; the faces are the planes z = 0 (points at x, y > 0),
    x = 0 (y, z > 0) and, with ``planes=3``, y = 0 (x, z > 0). Each face holds
    ``cols x rows`` points at ``pitch``, starting one pitch away from the shared edges,
    so no point lies on two faces. Returns ids (N,) int64, points (N, 3).
    """
    if planes not in (2, 3):
        raise ValueError(f"a box target has 2 or 3 planes, got {planes}")
    _, g = planar_grid(cols, rows, pitch)
    a, b = g[:, 0] + pitch, g[:, 1] + pitch
    zero = np.zeros(len(g))
    faces = [np.column_stack([a, b, zero]), np.column_stack([zero, a, b]),
             np.column_stack([a, zero, b])][:planes]
    pts = np.vstack(faces)
    return np.arange(len(pts), dtype=np.int64), pts


def random_3d_points(n: int, center=(0.0, 0.0, 0.0), extent: float = 10.0,
                     seed=None) -> tuple[np.ndarray, np.ndarray]:
    """n points uniform in a cube of side ``extent`` about ``center``: ids (n,), points (n, 3)."""
    if n < 1:
        raise ValueError(f"need at least one point, got {n}")
    rng = np.random.default_rng(seed)
    pts = np.asarray(center, float) + extent * (rng.random((int(n), 3)) - 0.5)
    return np.arange(int(n), dtype=np.int64), pts
