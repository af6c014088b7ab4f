"""Para-catadioptric camera (parabolic mirror + orthographic camera), docs/epipolar.md §1.3–1.4.

Synopsis::

    m = ParaCatadioptricModel(r=300.0, x0=639.5, y0=479.5, image_size=(1280, 960))
    pixels = m.project(points)                  # (N, 3) -> (N, 2)
    origins, directions = m.unproject(pixels)   # (N, 2) -> (N, 3), (N, 3)
    B = m.lift_matrix()                         # (3, 4): direction ~ B @ sturm_lift(pixels).T

Parameters (Sturm's effective intrinsics): ``r`` px, the radius of the image of the
horizon (directions at 90° from the mirror axis); ``(x0, y0)`` px, the image of the
mirror axis.

Frame (Barreto's convention, docs/epipolar.md §1.4 last bullet): centre at the mirror's focus,
optical axis +z pointing into the scene at the image centre, x right, y down — the
camera frame of every other model here. For a point ``D`` in that frame

    (u, v) = (x0, y0) + r (D_x, D_y) / (|D| + D_z)

and the back-projection of a pixel with offset ``d = (u - x0, v - y0)`` is

    direction ~ (2 r d_x, 2 r d_y, r² - |d|²)                (positive scale)

Sturm's frame (docs/epipolar.md §1.3) differs only by the sign of Z (his image centre looks
along -Z): ``D_Sturm = diag(1, 1, -1) D_here`` and ``lift_matrix() = diag(1, 1, -1) B_c``
with Sturm's ``B_c``. The camera sees every direction except -z (the blind spot behind
the mirror, which images at infinity): a field of view beyond 180° (|d| > r are
directions behind the camera, z < 0). Every pixel inside the image is valid.
``project`` returns NaN only for X = 0 and the -z direction; it does not clip to
the image rectangle (use :meth:`in_image`).

Equivalence (docs/epipolar.md §1.5): the same rays as
``DivisionModel(x0, y0, f=r/2, xi_d=-1/r²)`` — see :meth:`as_division`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ._parametric import FieldModel, quiet, scaled_points
from .base import ModelError, as_points, normalize, register
from .division import DivisionModel, sturm_lift

__all__ = ["ParaCatadioptricModel", "sturm_lift"]


@register
@dataclass(frozen=True)
class ParaCatadioptricModel(FieldModel):
    """Para-catadioptric camera with Sturm's intrinsics (r, x0, y0), Barreto's frame.

    Fields: r (px, > 0), x0, y0 (px), image_size (width, height) px.
    """

    r: float
    x0: float
    y0: float
    image_size: tuple[int, int] = None

    name: ClassVar[str] = "para"
    kind: ClassVar[str] = "central"
    param_names: ClassVar[tuple[str, ...]] = ("r", "x0", "y0")

    def __post_init__(self):
        self._init_fields()
        if self.r <= 0:
            raise ModelError(f"para-catadioptric horizon radius r must be positive, got {self.r}")

    @quiet
    def project(self, points: np.ndarray) -> np.ndarray:
        """points (N, 3) camera frame -> pixels (N, 2); NaN for X = 0 or X along -z."""
        P = scaled_points(points)
        s2 = P[:, 0] ** 2 + P[:, 1] ** 2
        z = P[:, 2]
        n = np.sqrt(s2 + z * z)
        # r / (|D| + D_z), written without cancellation when D_z < 0
        k = np.where(z >= 0, self.r / (n + z), self.r * (n - z) / np.where(s2 > 0, s2, 1.0))
        uv = np.stack([self.x0 + k * P[:, 0], self.y0 + k * P[:, 1]], axis=1)
        ok = (n > 0) & ((z > 0) | (s2 > 0))
        uv[~ok] = np.nan
        return uv

    @quiet
    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """pixels (N, 2) -> (origins (N, 3) zeros, directions (N, 3) unit); NaN outside the image."""
        q = as_points(pixels, 2, "pixels")
        dx, dy = q[:, 0] - self.x0, q[:, 1] - self.y0
        r = self.r
        d = normalize(np.stack([2 * r * dx, 2 * r * dy, r * r - dx * dx - dy * dy], axis=1))
        d[~self.in_image(q)] = np.nan
        o = np.where(np.isfinite(d), 0.0, np.nan)
        return o, d

    def lift_matrix(self) -> np.ndarray:
        """(3, 4) back-projection on Sturm's 4-lift, in this model's frame.

        ``direction ~ B @ (u² + v², u, v, 1)`` with a positive scale;
        ``B = diag(1, 1, -1) @ B_c`` where ``B_c`` is Sturm's eq. 5 (docs/epipolar.md §1.3):
        ``[[0, 2r, 0, -2r x0], [0, 0, 2r, -2r y0], [-1, 2x0, 2y0, r² - x0² - y0²]]``.
        Its right null vector is ``(r² + x0² + y0², x0, y0, 1)``
        ([S] eq. 10, docs/epipolar.md §1.3).
        """
        r, x0, y0 = self.r, self.x0, self.y0
        return np.array([[0.0, 2 * r, 0.0, -2 * r * x0],
                         [0.0, 0.0, 2 * r, -2 * r * y0],
                         [-1.0, 2 * x0, 2 * y0, r * r - x0 * x0 - y0 * y0]])

    def as_division(self) -> DivisionModel:
        """The division model casting the same rays: centre (x0, y0), f = r/2, ξ_d = -1/r²."""
        return DivisionModel(cx=self.x0, cy=self.y0, f=self.r / 2, xi_d=-1.0 / self.r ** 2,
                             image_size=self.image_size)
