"""Kannala–Brandt fisheye model, as OpenCV's ``cv2.fisheye`` — extended beyond 180°.

Synopsis::

    m = FisheyeModel(fx=300, fy=300, cx=639.5, cy=479.5, k1=0.02, k2=-0.005,
                     image_size=(1280, 960))          # theta_limit: where r(θ) peaks, ≤ π
    pixels = m.project(points)                          # (N, 3) -> (N, 2)
    origins, directions = m.unproject(pixels)           # (N, 2) -> (N, 3), (N, 3)

Model (camera frame: centre at the origin, z forward, x right, y down). For a point
``X = (x, y, z)`` at angle ``θ = atan2(√(x²+y²), z)`` from the optical axis,

    r(θ) = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)
    (u, v) = (fx r(θ) x / √(x²+y²) + cx,  fy r(θ) y / √(x²+y²) + cy)

which is ``cv2.fisheye.projectPoints`` (zero skew) for points in front. OpenCV only
handles points in front (θ < 90°); here θ may exceed π/2 (a field of view beyond
180°). Valid domain: ``θ < theta_limit``, the first angle where r(θ) stops
increasing (capped at π), or the given ``theta_max`` (in (0, π]) when smaller — so
a parameter update in an optimiser never invalidates the model. ``project`` returns
NaN outside the domain (it does not clip to the image rectangle); ``unproject``
returns NaN outside the image or for radii ``r ≥ r(theta_limit)``, and solves θ
from r by safeguarded Newton iterations to 1e-14 rad.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import ClassVar, Optional

import numpy as np

from ._parametric import FieldModel, quiet, scaled_points, smallest_positive_root, solve_increasing
from .base import ModelError, as_points, register

THETA_TOL = 1e-14      # rad


@functools.lru_cache(maxsize=256)
def kb_theta_limit(k1: float, k2: float, k3: float, k4: float) -> float:
    """First θ where ``θ (1 + k1 θ² + … + k4 θ⁸)`` stops increasing, capped at π.

    Its derivative is ``1 + 3 k1 t + 5 k2 t² + 7 k3 t³ + 9 k4 t⁴`` with ``t = θ²``.
    """
    t = smallest_positive_root([1.0, 3 * k1, 5 * k2, 7 * k3, 9 * k4])
    return min(math.pi, math.sqrt(t))


@register
@dataclass(frozen=True)
class FisheyeModel(FieldModel):
    """Kannala–Brandt fisheye (k1..k4), OpenCV's ``cv2.fisheye`` model with zero skew.

    Fields: fx, fy (px, > 0), cx, cy (px), k1..k4, image_size (width, height) px,
    theta_max (rad in (0, π], optional: an upper bound on the field of view).
    :attr:`theta_limit` is the effective limit of the valid domain ``θ < theta_limit``.
    """

    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    k3: float = 0.0
    k4: float = 0.0
    image_size: tuple[int, int] = None
    theta_max: Optional[float] = field(default=None)

    name: ClassVar[str] = "fisheye"
    kind: ClassVar[str] = "central"
    param_names: ClassVar[tuple[str, ...]] = ("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4")
    optional_names: ClassVar[tuple[str, ...]] = ("theta_max",)

    def __post_init__(self):
        self._init_fields()
        if self.fx <= 0 or self.fy <= 0:
            raise ModelError(f"fisheye focal lengths must be positive, got fx={self.fx}, fy={self.fy}")
        if self.theta_max is not None and not 0 < self.theta_max <= math.pi:
            raise ModelError(f"fisheye theta_max must be in (0, π] rad, got {self.theta_max}")

    @property
    def theta_limit(self) -> float:
        """Effective limit (rad) of the valid domain θ < theta_limit:
        ``min(theta_max, kb_theta_limit(k1..k4))``."""
        lim = kb_theta_limit(self.k1, self.k2, self.k3, self.k4)
        return lim if self.theta_max is None else min(self.theta_max, lim)

    def _r(self, theta: np.ndarray) -> np.ndarray:
        t2 = theta * theta
        return theta * (1 + t2 * (self.k1 + t2 * (self.k2 + t2 * (self.k3 + t2 * self.k4))))

    def _dr(self, theta: np.ndarray) -> np.ndarray:
        t2 = theta * theta
        return 1 + t2 * (3 * self.k1 + t2 * (5 * self.k2 + t2 * (7 * self.k3 + t2 * 9 * self.k4)))

    # --- geometry -------------------------------------------------------------------
    @quiet
    def project_jacobian(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (N, 2) of finite points (N, 3) (as :meth:`project`, NaN outside the
        domain), ∂pixels/∂points (N, 2, 3) px per unit and ∂pixels/∂params (N, 2, 8) in
        :attr:`param_names` order."""
        P = np.asarray(points, dtype=float)
        uv = self.project(P)
        X, Y, Z = P[:, 0], P[:, 1], P[:, 2]
        rho = np.hypot(X, Y)
        n2 = rho * rho + Z * Z
        theta = np.arctan2(rho, Z)
        on_axis = rho == 0
        c = np.where(on_axis, 1.0, X / np.where(on_axis, 1.0, rho))     # cos φ, sin φ
        s = np.where(on_axis, 0.0, Y / np.where(on_axis, 1.0, rho))
        q = np.where(on_axis, 1.0 / Z, self._r(theta) / np.where(on_axis, 1.0, rho))   # r / ρ
        dr = self._dr(theta) / n2
        # ∂(x_d, y_d)/∂P with x_d = r(θ) cos φ, y_d = r(θ) sin φ
        J = np.stack([dr * Z * c * c + q * s * s, (dr * Z - q) * c * s, -dr * rho * c,
                      (dr * Z - q) * c * s, dr * Z * s * s + q * c * c, -dr * rho * s],
                     axis=1).reshape(-1, 2, 3)
        JX = np.array([self.fx, self.fy])[None, :, None] * J
        t2 = theta * theta
        powers = theta[:, None] * t2[:, None] ** np.arange(1, 5)          # θ³, θ⁵, θ⁷, θ⁹
        Jp = np.zeros((len(P), 2, 8))
        Jp[:, 0, 0], Jp[:, 1, 1] = (uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy
        Jp[:, 0, 2] = Jp[:, 1, 3] = 1.0
        Jp[:, 0, 4:], Jp[:, 1, 4:] = self.fx * c[:, None] * powers, self.fy * s[:, None] * powers
        return uv, JX, Jp

    @quiet
    def project(self, points: np.ndarray) -> np.ndarray:
        """points (N, 3) camera frame -> pixels (N, 2); NaN where θ ≥ theta_limit or X = 0."""
        P = scaled_points(points)
        rho = np.hypot(P[:, 0], P[:, 1])
        theta = np.arctan2(rho, P[:, 2])
        ok = (theta < self.theta_limit) & ((rho > 0) | (P[:, 2] > 0))
        r = self._r(theta)
        s = np.where(rho > 0, r / np.where(rho > 0, rho, 1.0), 0.0)
        uv = np.stack([self.fx * s * P[:, 0] + self.cx, self.fy * s * P[:, 1] + self.cy], axis=1)
        uv[~ok] = np.nan
        return uv

    @quiet
    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pixels (N, 2) -> (origins (N, 3) zeros, directions (N, 3) unit).

        NaN rows outside the image or where r ≥ r(theta_limit).
        """
        q = as_points(pixels, 2, "pixels")
        a = (q[:, 0] - self.cx) / self.fx
        b = (q[:, 1] - self.cy) / self.fy
        rd = np.hypot(a, b)
        tmax = self.theta_limit
        ok = self.in_image(q) & (rd < self._r(tmax))
        rd0 = np.where(ok, rd, 0.0)
        theta = solve_increasing(self._r, self._dr, rd0, np.full_like(rd0, tmax), tol=THETA_TOL)
        ok &= theta < tmax
        s = np.where(rd0 > 0, np.sin(theta) / np.where(rd0 > 0, rd0, 1.0), 0.0)
        d = np.stack([s * a, s * b, np.cos(theta)], axis=1)
        d[~ok] = np.nan
        o = np.where(ok[:, None], 0.0, np.nan) * np.ones((1, 3))
        return o, d

    # --- OpenCV interop -----------------------------------------------------------------
    def camera_matrix(self) -> np.ndarray:
        """(3, 3) camera matrix K for ``cv2.fisheye``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def dist_coeffs(self) -> np.ndarray:
        """(4,) ``cv2.fisheye`` distortion coefficients (k1, k2, k3, k4)."""
        return np.array([self.k1, self.k2, self.k3, self.k4])
