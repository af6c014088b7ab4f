"""Division model of radial distortion (docs/epipolar.md §1.5, Barreto–Daniilidis).

Synopsis::

    m = DivisionModel(cx=639.5, cy=479.5, f=500.0, xi_d=-4e-7, image_size=(1280, 960))
    pixels = m.project(points)                  # (N, 3) -> (N, 2)
    origins, directions = m.unproject(pixels)   # (N, 2) -> (N, 3), (N, 3)
    B = m.lift_matrix()                         # (3, 4): direction ~ B @ sturm_lift(pixels).T

Model (camera frame: centre at the origin, z forward, x right, y down). With the
distorted offset ``d = (u - cx, v - cy)`` in pixels from the distortion centre, the
undistorted offset is ``d / (1 + ξ_d |d|²)`` (ξ_d in px⁻², barrel for ξ_d < 0), a
pinhole image of focal ``f`` px; the ray is therefore

    direction ~ (d_x / f, d_y / f, 1 + ξ_d |d|²)            (positive scale)

which stays defined past the "horizon" ``|d| = 1/√(-ξ_d)`` of a barrel model: there
the ray turns behind the camera (z < 0), so a barrel division camera sees every
direction except -z (a field of view beyond 180°; the ray angle is monotonic in
|d| for ξ_d ≤ 0). For ξ_d > 0 (pincushion) the valid domain is ``|d| < 1/√ξ_d``,
where the ray angle stops increasing. The forward map is the smaller root of
``ξ_d f s ρ² - c ρ + f s = 0`` (ρ = |d|, s = √(X²+Y²), c = Z), i.e. [B]'s
``ð(x) ~ (x, y, (z + √(z² − 4ξ_d(x²+y²)))/2)`` in stable form (docs/epipolar.md §1.5).

Para ≡ division (docs/epipolar.md §1.5): ``ParaCatadioptricModel(r, x0, y0)`` casts exactly the
same rays (same sign, in this frame) as ``DivisionModel(x0, y0, f=r/2, xi_d=-1/r²)``.

``project`` returns NaN outside the domain (no clipping to the image rectangle);
``unproject`` returns NaN outside the image or the domain. ξ_d is the distortion
parameter only; it is unrelated to the sphere parameter ξ of :class:`UnifiedModel`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._parametric import FieldModel, quiet, scaled_points
from .base import ModelError, as_points, normalize, register


def sturm_lift(pixels: np.ndarray) -> np.ndarray:
    """Sturm's 4-lift of image points ([S] eq. 4, docs/epipolar.md §1.3) with q3 = 1.

    pixels: (N, 2) (u, v). Returns (N, 4) rows ``(u² + v², u, v, 1)``.
    """
    q = as_points(pixels, 2, "pixels")
    return np.column_stack([q[:, 0] ** 2 + q[:, 1] ** 2, q[:, 0], q[:, 1], np.ones(len(q))])


@register
@dataclass(frozen=True)
class DivisionModel(FieldModel):
    """One-parameter division model: centre (cx, cy) px, focal f px (> 0), ξ_d px⁻².

    Fields: cx, cy, f, xi_d, image_size (width, height) px.
    """

    cx: float
    cy: float
    f: float
    xi_d: float
    image_size: tuple[int, int] = None

    name: ClassVar[str] = "division"
    kind: ClassVar[str] = "central"
    param_names: ClassVar[tuple[str, ...]] = ("cx", "cy", "f", "xi_d")

    def __post_init__(self):
        self._init_fields()
        if self.f <= 0:
            raise ModelError(f"division model focal length f must be positive, got {self.f}")

    @quiet
    def project(self, points: np.ndarray) -> np.ndarray:
        """points (N, 3) camera frame -> pixels (N, 2); NaN outside the valid domain."""
        P = scaled_points(points)
        f, xi = self.f, self.xi_d
        s2 = P[:, 0] ** 2 + P[:, 1] ** 2
        c = P[:, 2]
        disc = c * c - 4 * xi * f * f * s2
        ok = (disc > 0) & ((c >= 0) | ((xi < 0) & (s2 > 0)))
        sq = np.sqrt(np.where(ok, disc, 1.0))
        # pixel offset = k (X, Y): k = ρ / s from the stable root of the quadratic
        k_front = 2 * f / (c + sq)
        k_back = (c - sq) / (2 * xi * f * np.where(s2 > 0, s2, 1.0))
        k = np.where(c >= 0, k_front, k_back)
        uv = np.stack([self.cx + k * P[:, 0], self.cy + k * P[:, 1]], axis=1)
        uv[~ok] = np.nan
        return uv

    @quiet
    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pixels (N, 2) -> (origins (N, 3) zeros, directions (N, 3) unit).

        NaN rows outside the image, or (ξ_d > 0) where ``ξ_d |d|² ≥ 1``.
        """
        q = as_points(pixels, 2, "pixels")
        dx, dy = q[:, 0] - self.cx, q[:, 1] - self.cy
        rho2 = dx * dx + dy * dy
        ok = self.in_image(q)
        if self.xi_d > 0:
            ok &= self.xi_d * rho2 < 1
        d = normalize(np.stack([dx / self.f, dy / self.f, 1 + self.xi_d * rho2], axis=1))
        d[~ok] = np.nan
        o = np.where(np.isfinite(d), 0.0, np.nan)
        return o, d

    def lift_matrix(self) -> np.ndarray:
        """(3, 4) B with ray direction ``~ B @ (u²+v², u, v, 1)`` (positive scale), this frame.

        ``B = diag(1/f, 1/f, 1) @ B_d`` with the division back-projection of docs/epipolar.md §1.6,
        ``B_d = [[0,1,0,−cx],[0,0,1,−cy],[ξ_d, −2ξ_d cx, −2ξ_d cy, 1+ξ_d(cx²+cy²)]]``.
        """
        cx, cy, xi = self.cx, self.cy, self.xi_d
        Bd = np.array([[0.0, 1.0, 0.0, -cx],
                       [0.0, 0.0, 1.0, -cy],
                       [xi, -2 * xi * cx, -2 * xi * cy, 1 + xi * (cx * cx + cy * cy)]])
        return np.diag([1 / self.f, 1 / self.f, 1.0]) @ Bd
