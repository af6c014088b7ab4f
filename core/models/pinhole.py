"""Pinhole camera with Brown–Conrady distortion, exactly as OpenCV's ``cv2.projectPoints``.

Synopsis::

    m = PinholeModel(fx=800, fy=800, cx=639.5, cy=359.5, k1=-0.2, k2=0.05,
                     image_size=(1280, 720))
    pixels = m.project(points)                 # (N, 3) camera frame -> (N, 2)
    origins, directions = m.unproject(pixels)  # (N, 2) -> (N, 3) zeros, (N, 3) unit
    K, dist = m.camera_matrix(), m.dist_coeffs()      # OpenCV interop
    m2 = PinholeModel.from_opencv(K, dist, (1280, 720))

Model (camera frame: centre at the origin, z forward, x right, y down). For a point
``X`` with ``z > 0``: ``(x, y) = (X/Z, Y/Z)``, ``r² = x² + y²``,

    x_d = x (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2 x²)
    y_d = y (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y²) + 2 p2 x y
    (u, v) = (fx x_d + cx, fy y_d + cy)

Valid domain (where both directions are defined and inverse to each other): points
in front (``z > 0``) whose normalised radius satisfies ``r < r_max`` — ``r_max`` is the
first radius where the radial map ``r ↦ r (1 + k1 r² + k2 r⁴ + k3 r⁶)`` stops increasing
(``inf`` when it never does; see :func:`brown_radius_limit`) — and where the Jacobian of
the full map (with the tangential terms) has a positive determinant. ``project``
returns NaN outside that domain; it does not clip to the image rectangle (use
:meth:`in_image`). ``unproject`` returns NaN for pixels outside the image or whose
undistorted position falls outside the domain. Undistortion is Newton's method on
the full 2D map, started from the exact inverse of the radial part, iterated to a
residual below 1e-12 in normalised coordinates (not OpenCV's fixed 5 iterations).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._parametric import FieldModel, quiet, scaled_points, smallest_positive_root, solve_increasing
from .base import ModelError, normalize, register

UNDISTORT_TOL = 1e-12      # residual of the distortion map at the solution, normalised units


@functools.lru_cache(maxsize=256)
def brown_radius_limit(k1: float, k2: float, k3: float = 0.0) -> float:
    """First normalised radius where ``r (1 + k1 r² + k2 r⁴ + k3 r⁶)`` stops increasing.

    Its derivative is ``1 + 3 k1 s + 5 k2 s² + 7 k3 s³`` with ``s = r²``; returns the
    square root of its smallest positive root, or ``inf``.
    """
    return math.sqrt(smallest_positive_root([1.0, 3 * k1, 5 * k2, 7 * k3]))


@quiet
def brown_distort(x: np.ndarray, y: np.ndarray, k1: float, k2: float, k3: float,
                  p1: float, p2: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distorted normalised coordinates and the Jacobian determinant of the map.

    x, y: (N,) undistorted normalised coordinates. Returns (x_d (N,), y_d (N,), det (N,)).
    """
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    a, b, c, d = _brown_jacobian(x, y, radial, r2, k1, k2, k3, p1, p2)
    return xd, yd, a * d - b * c


def brown_param_jacobian(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Derivatives of (x_d, y_d) w.r.t. (k1, k2, k3, p1, p2) at x, y (N,): two (N, 5)."""
    r2 = x * x + y * y
    r4 = r2 * r2
    xy2 = 2 * x * y
    dx = np.stack([x * r2, x * r4, x * r4 * r2, xy2, r2 + 2 * x * x], axis=1)
    dy = np.stack([y * r2, y * r4, y * r4 * r2, r2 + 2 * y * y, xy2], axis=1)
    return dx, dy


def brown_point_jacobian(x, y, k1, k2, k3, p1, p2) -> tuple[np.ndarray, ...]:
    """(x_d, y_d) (N,) and their Jacobian (a, b, c, d) = ∂(x_d, y_d)/∂(x, y) (N,) each."""
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return (xd, yd, *_brown_jacobian(x, y, radial, r2, k1, k2, k3, p1, p2))


def _brown_jacobian(x, y, radial, r2, k1, k2, k3, p1, p2):
    dradial = k1 + r2 * (2 * k2 + 3 * k3 * r2)          # d radial / d r²
    a = radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x      # d x_d / d x
    b = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y               # d x_d / d y = d y_d / d x
    d = radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x      # d y_d / d y
    return a, b, b, d


@quiet
def brown_undistort(xd: np.ndarray, yd: np.ndarray, k1: float, k2: float, k3: float,
                    p1: float, p2: float, r_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Invert :func:`brown_distort` inside the valid domain (``r < r_max``, det > 0).

    xd, yd: (N,) distorted normalised coordinates. Returns (x, y) (N,) each, NaN
    where the inverse does not exist in the domain or Newton did not converge.
    """
    xd = np.asarray(xd, dtype=float)
    yd = np.asarray(yd, dtype=float)
    rd = np.hypot(xd, yd)

    def g(r):
        r2 = r * r
        return r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3)))

    def dg(r):
        r2 = r * r
        return 1 + r2 * (3 * k1 + r2 * (5 * k2 + r2 * 7 * k3))

    # start: the exact inverse of the radial part alone (clamped below the radial
    # limit: with tangential terms a point just inside r_max may distort beyond it)
    ok = np.isfinite(rd)
    if math.isinf(r_max):
        hi = np.maximum(np.where(ok, rd, 1.0), 1.0)
        for _ in range(64):
            short = g(hi) < rd
            if not short.any():
                break
            hi = np.where(short, 2 * hi, hi)
        rd0 = np.where(ok, rd, 0.0)
    else:
        hi = np.full_like(rd, r_max)
        rd0 = np.where(ok, np.minimum(rd, g(r_max)), 0.0)
    r = solve_increasing(g, dg, rd0, hi, tol=1e-15)
    scale = np.where(rd > 0, r / np.where(rd > 0, rd, 1.0), 1.0)
    x = np.where(ok, xd * scale, np.nan)
    y = np.where(ok, yd * scale, np.nan)

    # Newton on the full map (tangential terms)
    if p1 != 0 or p2 != 0:
        for _ in range(50):
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            ex = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x) - xd
            ey = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y - yd
            a, b, c, d = _brown_jacobian(x, y, radial, r2, k1, k2, k3, p1, p2)
            det = a * d - b * c
            sx = (d * ex - b * ey) / det
            sy = (a * ey - c * ex) / det
            x = x - sx
            y = y - sy
            step = np.hypot(sx, sy)
            if not (step > 1e-15 * (1 + np.hypot(x, y))).any():
                break
    ex, ey, det = brown_distort(x, y, k1, k2, k3, p1, p2)
    good = ((np.hypot(ex - xd, ey - yd) <= UNDISTORT_TOL * (1 + rd))
            & (np.hypot(x, y) < r_max) & (det > 0))
    return np.where(good, x, np.nan), np.where(good, y, np.nan)


@register
@dataclass(frozen=True)
class PinholeModel(FieldModel):
    """Pinhole + Brown–Conrady (k1, k2, p1, p2, k3), OpenCV's 5-coefficient model.

    Fields: fx, fy (px, > 0), cx, cy (px), k1, k2, p1, p2, k3 (unitless),
    image_size (width, height) px. See the module docstring for the map and its
    valid domain; :attr:`r_max` is the normalised radius limit.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    k3: float = 0.0
    image_size: tuple[int, int] = None

    name: ClassVar[str] = "pinhole"
    kind: ClassVar[str] = "central"
    param_names: ClassVar[tuple[str, ...]] = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3")

    def __post_init__(self):
        self._init_fields()
        if self.fx <= 0 or self.fy <= 0:
            raise ModelError(f"pinhole focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @property
    def r_max(self) -> float:
        """Normalised radius where the radial distortion stops being monotonic (or inf)."""
        return brown_radius_limit(self.k1, self.k2, self.k3)

    @quiet
    def project_jacobian(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (N, 2) of finite points (N, 3) (as :meth:`project`, NaN outside the
        domain), ∂pixels/∂points (N, 2, 3) px per unit and ∂pixels/∂params (N, 2, 9) in
        :attr:`param_names` order."""
        P = np.asarray(points, dtype=float)
        uv = self.project(P)
        iz = 1.0 / np.where(P[:, 2] > 0, P[:, 2], 1.0)
        x, y = P[:, 0] * iz, P[:, 1] * iz
        xd, yd, a, b, c, d = brown_point_jacobian(x, y, self.k1, self.k2, self.k3, self.p1, self.p2)
        dxy = np.zeros((len(P), 2, 3))               # ∂(x, y)/∂P
        dxy[:, 0, 0] = dxy[:, 1, 1] = iz
        dxy[:, 0, 2], dxy[:, 1, 2] = -x * iz, -y * iz
        f = np.array([self.fx, self.fy])[None, :, None]
        JX = f * (np.stack([a, b, c, d], axis=1).reshape(-1, 2, 2) @ dxy)
        dkx, dky = brown_param_jacobian(x, y)
        Jp = np.zeros((len(P), 2, 9))
        Jp[:, 0, 0], Jp[:, 1, 1], Jp[:, 0, 2], Jp[:, 1, 3] = xd, yd, 1.0, 1.0
        Jp[:, 0, 4:] = self.fx * dkx[:, [0, 1, 3, 4, 2]]
        Jp[:, 1, 4:] = self.fy * dky[:, [0, 1, 3, 4, 2]]
        return uv, JX, Jp

    # --- geometry -------------------------------------------------------------------
    @quiet
    def project(self, points: np.ndarray) -> np.ndarray:
        """points (N, 3) camera frame -> pixels (N, 2); NaN outside the valid domain."""
        P = scaled_points(points)
        z = P[:, 2]
        front = z > 0
        zs = np.where(front, z, 1.0)
        x, y = P[:, 0] / zs, P[:, 1] / zs
        xd, yd, det = brown_distort(x, y, self.k1, self.k2, self.k3, self.p1, self.p2)
        ok = front & (np.hypot(x, y) < self.r_max) & (det > 0)
        return self._to_pixels(xd, yd, ok)

    @quiet
    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pixels (N, 2) -> (origins (N, 3) zeros, directions (N, 3) unit, z > 0).

        NaN rows outside the image or outside the valid domain.
        """
        xd, yd = self._from_pixels(pixels)
        x, y = brown_undistort(xd, yd, self.k1, self.k2, self.k3, self.p1, self.p2, self.r_max)
        d = normalize(np.stack([x, y, np.ones_like(x)], axis=1))
        o = np.where(np.isfinite(d), 0.0, np.nan)
        return o, d

    # --- OpenCV interop -----------------------------------------------------------------
    def camera_matrix(self) -> np.ndarray:
        """(3, 3) OpenCV camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def dist_coeffs(self) -> np.ndarray:
        """(5,) OpenCV distortion coefficients (k1, k2, p1, p2, k3)."""
        return np.array([self.k1, self.k2, self.p1, self.p2, self.k3])

    @classmethod
    def from_opencv(cls, K: np.ndarray, dist: np.ndarray, image_size) -> "PinholeModel":
        """Model from OpenCV's K (3, 3, zero skew) and distortion (0, 4, 5 or more
        coefficients; any beyond the fifth must be zero)."""
        K = np.asarray(K, dtype=float)
        if K.shape != (3, 3) or not np.allclose(K[2], [0, 0, 1]) or K[1, 0] != 0:
            raise ModelError(f"camera matrix must be [[fx,0,cx],[0,fy,cy],[0,0,1]], got {K.tolist()}")
        if K[0, 1] != 0:
            raise ModelError(f"camera matrix skew {K[0, 1]} is not supported by the pinhole model")
        dist = np.zeros(0) if dist is None else np.asarray(dist, dtype=float).reshape(-1)
        if dist.size > 5 and np.any(dist[5:] != 0):
            raise ModelError("only OpenCV's 5 distortion coefficients (k1,k2,p1,p2,k3) are supported")
        c = np.zeros(5)
        c[:min(5, dist.size)] = dist[:5]
        return cls(fx=K[0, 0], fy=K[1, 1], cx=K[0, 2], cy=K[1, 2], k1=c[0], k2=c[1], p1=c[2],
                   p2=c[3], k3=c[4], image_size=image_size)
