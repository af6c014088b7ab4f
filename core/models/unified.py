"""Unified (sphere) central catadioptric model of Mei, with Brown distortion.

Synopsis::

    m = UnifiedModel(xi=0.9, fx=400, fy=400, cx=511.5, cy=383.5, k1=-0.05,
                     skew=0.3, image_size=(1024, 768))
    pixels = m.project(points)                  # (N, 3) -> (N, 2)
    origins, directions = m.unproject(pixels)   # (N, 2) -> (N, 3), (N, 3)

Model (camera frame: centre at the origin, z forward, x right, y down), as OpenCV's
``cv2.omnidir`` and Mei's: the point is put on the unit sphere, ``Xs = X/|X|``,
then projected from ``(0, 0, -ξ)`` onto the normalised plane,

    (x, y) = (Xs_x, Xs_y) / (Xs_z + ξ)

then distorted by Brown's k1, k2, p1, p2 (:func:`core.models.pinhole.brown_distort`,
k3 = 0) and mapped by ``(u, v) = (fx x_d + s y_d + cx, fy y_d + cy)`` with the skew
``s`` (px; ``cv2.omnidir``'s K[0, 1], which it fits unless CALIB_FIX_SKEW). Equivalently
(Barreto's form) ``(x, y)`` is the perspective image of ``(X, Y, Z + ξ|X|)``.

ξ = 0 is a pinhole, 0 < ξ < 1 a hyperbolic (or elliptic) mirror, ξ = 1 a parabolic
mirror; ξ > 1 is accepted up to ``XI_MAX`` = 2 (exclusive), as fitted to wide
fisheye lenses. Valid domain, with θ the angle from +z:

* ``cos θ > max(-ξ, -1/ξ) + COS_MARGIN`` — in front of the projection centre
  (``z + ξ|X| > 0``) and, for ξ > 1, on the part of the sphere where the radial map
  ``θ ↦ sin θ / (cos θ + ξ)`` still increases (its derivative ∝ ``1 + ξ cos θ``);
  ξ = 1 sees every direction except -z;
* normalised radius below the distortion limit ``r_max`` (monotonic radial
  distortion, positive Jacobian determinant), as for :class:`PinholeModel`.

``project`` returns NaN outside the domain (no clipping to the image rectangle);
``unproject`` returns NaN outside the image or the domain. Lifting to the sphere
uses the forward root ``(ξ + √(1 + (1-ξ²) r²)) / (1 + r²)``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._parametric import FieldModel, quiet, scaled_points
from .base import ModelError, normalize, register
from .pinhole import (brown_distort, brown_param_jacobian, brown_point_jacobian, brown_radius_limit,
                      brown_undistort)

XI_MAX = 2.0
COS_MARGIN = 1e-9


@register
@dataclass(frozen=True)
class UnifiedModel(FieldModel):
    """Mei's unified sphere model: ξ, pinhole intrinsics, Brown k1, k2, p1, p2, skew.

    Fields: xi (0 ≤ ξ < 2), fx, fy (px, > 0), cx, cy (px), k1, k2, p1, p2, skew (px),
    image_size (width, height) px.
    """

    xi: float
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    skew: float = 0.0
    image_size: tuple[int, int] = None

    name: ClassVar[str] = "unified"
    kind: ClassVar[str] = "central"
    param_names: ClassVar[tuple[str, ...]] = ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2",
                                              "skew")

    def __post_init__(self):
        self._init_fields()
        if not 0 <= self.xi < XI_MAX:
            raise ModelError(f"unified model xi must be in [0, {XI_MAX}), got {self.xi}")
        if self.fx <= 0 or self.fy <= 0:
            raise ModelError(f"unified model focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @property
    def r_max(self) -> float:
        """Normalised radius where the radial distortion stops being monotonic (or inf)."""
        return brown_radius_limit(self.k1, self.k2)

    @property
    def cos_min(self) -> float:
        """Valid directions have cos θ > cos_min + COS_MARGIN (θ from +z)."""
        return -self.xi if self.xi <= 1 else -1.0 / self.xi

    # --- geometry -------------------------------------------------------------------
    @quiet
    def project_jacobian(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (N, 2) of finite points (N, 3) (as :meth:`project`, NaN outside the
        domain), ∂pixels/∂points (N, 2, 3) px per unit and ∂pixels/∂params (N, 2, 10) in
        :attr:`param_names` order. Uses (x, y) = (X, Y) / (Z + ξ|X|)."""
        P = np.asarray(points, dtype=float)
        uv = self.project(P)
        n = np.linalg.norm(P, axis=1)
        D = P[:, 2] + self.xi * n
        D = np.where(D > 0, D, 1.0)
        x, y = P[:, 0] / D, P[:, 1] / D
        # ∂D/∂P = ξ P/|X| + e_z;  ∂x/∂P = e_x / D − x ∂D/∂P / D
        dD = self.xi * P / np.where(n > 0, n, 1.0)[:, None]
        dD[:, 2] += 1.0
        dxy = -np.stack([x, y], axis=1)[:, :, None] * dD[:, None, :] / D[:, None, None]
        dxy[:, 0, 0] += 1.0 / D
        dxy[:, 1, 1] += 1.0 / D
        xd, yd, a, b, c, d = brown_point_jacobian(x, y, self.k1, self.k2, 0.0, self.p1, self.p2)
        A = np.stack([a, b, c, d], axis=1).reshape(-1, 2, 2)
        F = np.array([[self.fx, self.skew], [0.0, self.fy]])
        FA = F @ A                                      # ∂pixels/∂(x, y)
        JX = FA @ dxy
        dkx, dky = brown_param_jacobian(x, y)
        dk = np.stack([dkx[:, [0, 1, 3, 4]], dky[:, [0, 1, 3, 4]]], axis=1)   # ∂(x_d, y_d)/∂k
        Jp = np.zeros((len(P), 2, 10))
        Jp[:, :, 0] = (FA @ (-np.stack([x, y], axis=1) * (n / D)[:, None])[:, :, None])[:, :, 0]
        Jp[:, 0, 1], Jp[:, 1, 2], Jp[:, 0, 3], Jp[:, 1, 4], Jp[:, 0, 9] = xd, yd, 1.0, 1.0, yd
        Jp[:, :, 5:9] = F @ dk
        return uv, JX, Jp

    @quiet
    def project(self, points: np.ndarray) -> np.ndarray:
        """points (N, 3) camera frame -> pixels (N, 2); NaN outside the valid domain."""
        S = normalize(scaled_points(points))
        sx, sy, sz = S[:, 0], S[:, 1], S[:, 2]
        # 1 + cos θ without cancellation near θ = π
        one_plus = np.where(sz >= 0, 1 + sz, (sx * sx + sy * sy) / (1 - sz))
        den = one_plus + (self.xi - 1)
        ok = sz > self.cos_min + COS_MARGIN
        den = np.where(ok, den, 1.0)
        x, y = sx / den, sy / den
        xd, yd, det = brown_distort(x, y, self.k1, self.k2, 0.0, self.p1, self.p2)
        ok &= (np.hypot(x, y) < self.r_max) & (det > 0)
        return self._to_pixels(xd, yd, ok)

    @quiet
    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pixels (N, 2) -> (origins (N, 3) zeros, directions (N, 3) unit).

        NaN rows outside the image or outside the valid domain.
        """
        xd, yd = self._from_pixels(pixels)
        x, y = brown_undistort(xd, yd, self.k1, self.k2, 0.0, self.p1, self.p2, self.r_max)
        r2 = x * x + y * y
        xi = self.xi
        disc = 1 + (1 - xi * xi) * r2
        lam = np.where(disc > 0, (xi + np.sqrt(np.where(disc > 0, disc, 0.0))) / (1 + r2), np.nan)
        d = normalize(np.stack([lam * x, lam * y, lam - xi], axis=1))
        d[~(d[:, 2] > self.cos_min + COS_MARGIN)] = np.nan
        o = np.where(np.isfinite(d), 0.0, np.nan)
        return o, d

    def _to_pixels(self, xd, yd, ok):
        uv = super()._to_pixels(xd, yd, ok)
        uv[:, 0] += self.skew * yd
        return uv

    def _from_pixels(self, pixels):
        xd, yd = super()._from_pixels(pixels)
        return xd - self.skew / self.fx * yd, yd

    # --- OpenCV interop (cv2.omnidir conventions) ---------------------------------------
    def camera_matrix(self) -> np.ndarray:
        """(3, 3) camera matrix K, as ``cv2.omnidir``'s K (skew in K[0, 1])."""
        return np.array([[self.fx, self.skew, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def dist_coeffs(self) -> np.ndarray:
        """(4,) ``cv2.omnidir`` distortion coefficients (k1, k2, p1, p2)."""
        return np.array([self.k1, self.k2, self.p1, self.p2])
