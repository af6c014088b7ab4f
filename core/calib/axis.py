"""The axis of an axial camera: the line meeting a set of rays as closely as possible.

Linear in Plücker coordinates: the axis (a; m_a) meets the line (d; m), m = o × d, when
a·m + m_a·d = 0; the system A (a; m_a) = 0 has one row per ray. Its solution is then
refined by minimising the line–line distances Σ dist(axis, ray_i)² (scipy
least_squares over the axis' point and direction).

Shapes and frames: origins, directions (N, 3) in the model frame; the axis is returned
as its point nearest to the origin (3,) and a unit direction (3,).

Synopsis::

    axis_point, axis_dir = fit_axis(origins, directions)
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from core.calib.errors import CalibrationError
from core.geometry import frame_of


def _axis_candidates(A: np.ndarray) -> list[np.ndarray]:
    """Plücker 6-vectors (a; m_a) of lines nearly meeting all lines of the system A c = 0.

    The smallest right singular vector, and the lines (Klein quadric a·m_a = 0) in the
    span of the two smallest ones: with two axes (x-slit, pushbroom) the null space is
    2-dimensional and only its two Klein points are lines.
    """
    _, _, Vt = np.linalg.svd(A, full_matrices=False)
    out = [Vt[-1]]
    v1, v2 = Vt[-1], Vt[-2]

    def klein(u, w):
        return u[:3] @ w[3:] + w[:3] @ u[3:]

    # (cos θ v1 + sin θ v2) on the quadric: c11 cos² + 2 c12 cos sin + c22 sin² = 0
    c11, c22, c12 = klein(v1, v1) / 2, klein(v2, v2) / 2, klein(v1, v2) / 2
    for r in np.roots([c22, 2 * c12, c11]):
        if np.isreal(r):
            th = np.arctan(np.real(r))
            out.append(np.cos(th) * v1 + np.sin(th) * v2)
    return out


def fit_axis(origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Line meeting all the given lines as closely as possible (axial model).

    Among the SVD candidates (:func:`_axis_candidates`), the finite line with the
    smallest algebraic residual per unit direction is kept, projected onto the Klein
    quadric, then refined by minimising the line–line distances; both in units of the
    origins' RMS spread, so that the axis does not depend on the length unit.
    origins, directions: (N, 3). Returns (axis_point (3,) nearest to the origin,
    unit axis_dir (3,)). Raises CalibrationError when no finite axis exists.
    """
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    ctr = origins.mean(axis=0)
    spread = float(np.sqrt(np.mean(np.sum((origins - ctr) ** 2, axis=1))))
    scale = spread if np.isfinite(spread) and spread > 0 else 1.0
    o = (origins - ctr) / scale        # unit-free: the fit does not depend on the length unit
    m = np.cross(o, d)
    A = np.column_stack([m, d])
    best = None
    for v in _axis_candidates(A):
        na = np.linalg.norm(v[:3])
        if na < 1e-9:
            continue
        cost = np.linalg.norm(A @ v) / na
        if best is None or cost < best[0]:
            best = (cost, v)
    if best is None:
        raise CalibrationError("no finite axis meets the rays: the data are not axial")
    v = best[1]
    a = v[:3] / np.linalg.norm(v[:3])
    ma = v[3:] / np.linalg.norm(v[:3])
    ma = ma - (ma @ a) * a
    p0 = np.cross(a, ma)
    U = frame_of(a[None])[0]

    def line(x):
        p = p0 + x[0] * U[:, 0] + x[1] * U[:, 1]
        ax = U @ np.array([np.sin(x[3]), -np.sin(x[2]) * np.cos(x[3]),
                           np.cos(x[2]) * np.cos(x[3])])
        return p, ax

    def res(x):
        p, ax = line(x)
        n = np.cross(d, ax)
        nn = np.linalg.norm(n, axis=1)
        w = o - p
        return np.where(nn > 1e-9, np.einsum("ij,ij->i", w, n) / np.maximum(nn, 1e-9),
                        np.linalg.norm(np.cross(w, ax), axis=1))

    x = least_squares(res, np.zeros(4), method="trf").x
    p, ax = line(x)
    p = p * scale + ctr
    p = p - (p @ ax) * ax
    return p, ax
