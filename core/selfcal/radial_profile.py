"""The recovered cones of a radially symmetric camera, circle by circle (docs/algorithms.md §9.1).

Synopsis::

    prof = Profile.from_angles(radii_px, theta)  # central: ray angles θ ∈ [0, π] rad
    prof = Profile.central(radii_px, r)          # central from cone radii r = tan θ (θ < 90°)
    prof.theta_of(rr)                            # (N,) ray angle from the axis at image radii rr px
    prof.r_of(rr)                                # (N,) cone radius d tan θ (±inf at 90°)
    prof.radius_of_angle(th)                     # inverse of theta_of (increasing profiles)
    prof.with_focal(300.0)                       # central: the free scale fixed, θ ≈ r̆ / 300 near 0
    prof.rescaled(s)                             # central: the gauge tan θ → s tan θ

A circle's cone is its ray angle θ from the symmetry axis (rad, 0 … π: every direction
on the sphere, rays beyond 90° included) and its vertex d on the axis (thesis frame;
central: d = 1). The thesis's cone radius r = d tan θ (the base point of the line on
z = 0) is derived: it is infinite at 90° and negative beyond (the line, unoriented,
meets z = 0 on the other side). θ is interpolated between circles by a monotone cubic
(PCHIP) through θ(0) = 0 (the vertex d is held constant below the innermost circle);
outside [0, outermost circle] it is NaN: the camera is not calibrated there.

The central gauge (§9.3 step 5, the free "focal length"): the directions
(sin θ, cos θ) ↦ (s sin θ, cos θ), i.e. tan θ ↦ s tan θ; it keeps 0°, 90° and 180°.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from .errors import SelfCalibrationError


def gauge(theta, s: float) -> np.ndarray:
    """Ray angles (rad) under the central gauge: tan θ ↦ s tan θ, θ ∈ [0, π] kept in [0, π]."""
    theta = np.asarray(theta, float)
    return np.arctan2(s * np.sin(theta), np.cos(theta))


@dataclass(frozen=True)
class Profile:
    """Cones of the distortion circles: radii_px (n,) increasing, theta (n,) ray angles
    from the axis (rad), d (n,) vertices on the axis (thesis frame; central: d = 1, and
    θ up to the gauge of the module docstring); kind ``central``/``noncentral``."""

    radii_px: np.ndarray
    theta: np.ndarray
    d: np.ndarray
    kind: str

    @classmethod
    def from_angles(cls, radii_px, theta) -> "Profile":
        """Central, from ray angles θ (n,) rad in [0, π]."""
        return cls(np.asarray(radii_px, float), np.asarray(theta, float), np.ones(len(theta)), "central")

    @classmethod
    def central(cls, radii_px, r) -> "Profile":
        """Central, from the thesis's cone radii r = tan θ (d = 1; rays below 90°)."""
        return cls.from_angles(radii_px, np.arctan(np.asarray(r, float)))

    @classmethod
    def noncentral(cls, radii_px, rho, d) -> "Profile":
        """From slopes ρ = r / d and vertices d known up to the gauges of §9.3 step 4:
        the reflection z → -z (ρ → -ρ, d → -d) makes most slopes positive, and the
        scale and axial shift put the innermost vertex at d_0 = 1 (d ↦ 1 + (d - d_0) / |d_0|)."""
        rho, d = np.asarray(rho, float), np.asarray(d, float)
        if np.sum(rho) < 0:
            rho, d = -rho, -d
        d = 1.0 + (d - d[0]) / abs(d[0])
        return cls(np.asarray(radii_px, float), np.arctan(rho), d, "noncentral")

    @property
    def slope(self) -> np.ndarray:
        """(n,) r / d = tan θ, the tangent of each circle's ray angle to the axis."""
        return np.tan(self.theta)

    @property
    def r(self) -> np.ndarray:
        """(n,) the thesis's cone radii d tan θ (infinite at 90°, negative beyond)."""
        return self.d * np.tan(self.theta)

    def _interp(self, y0: float, y: np.ndarray) -> PchipInterpolator:
        return PchipInterpolator(np.concatenate([[0.0], self.radii_px]), np.concatenate([[y0], y]),
                                 extrapolate=False)

    def theta_of(self, radius_px) -> np.ndarray:
        """Ray angle θ (N,) rad at image radii px; NaN outside [0, outermost circle]."""
        return self._interp(0.0, self.theta)(np.asarray(radius_px, float))

    def dtheta_of(self, radius_px) -> np.ndarray:
        """dθ/dr̆ (N,) rad/px at image radii px; NaN outside [0, outermost circle]."""
        return self._interp(0.0, self.theta).derivative()(np.asarray(radius_px, float))

    def d_of(self, radius_px) -> np.ndarray:
        """Cone vertex d (N,) at image radii px; NaN outside [0, outermost circle]."""
        return self._interp(float(self.d[0]), self.d)(np.asarray(radius_px, float))

    def r_of(self, radius_px) -> np.ndarray:
        """Cone radius r = d tan θ (N,) at image radii px; NaN outside [0, outermost circle]."""
        return self.d_of(radius_px) * np.tan(self.theta_of(radius_px))

    def radius_of_angle(self, theta) -> np.ndarray:
        """Image radius px (N,) of ray angle θ rad (the inverse of :meth:`theta_of`); NaN
        outside the calibrated range or where the profile is not increasing."""
        th = np.concatenate([[0.0], self.theta])
        if not np.all(np.diff(th) > 0):
            return np.full(np.shape(theta), np.nan)
        return PchipInterpolator(th, np.concatenate([[0.0], self.radii_px]),
                                 extrapolate=False)(np.asarray(theta, float))

    def rescaled(self, s: float) -> "Profile":
        """Central: the profile under the gauge tan θ ↦ s tan θ (s > 0)."""
        if self.kind != "central":
            raise SelfCalibrationError("only a central profile has a free scale")
        return Profile.from_angles(self.radii_px, gauge(self.theta, s))

    def with_focal(self, focal_px: float, n_inner: int = 3) -> "Profile":
        """Central: the gauge fixed so that the innermost ``n_inner`` circles below 90°
        best fit tan θ = r̆ / focal_px (the free scale of §9.3 step 5, a "focal length")."""
        if self.kind != "central":
            raise SelfCalibrationError("only a central profile has a free focal scale")
        if not focal_px > 0:
            raise SelfCalibrationError(f"focal length must be positive, got {focal_px}")
        below = np.flatnonzero(self.theta < np.pi / 2)[:n_inner]
        if not len(below):
            raise SelfCalibrationError("no calibrated circle sees below 90°: the focal scale is undefined")
        t = np.tan(self.theta[below])
        s = float((self.radii_px[below] / focal_px) @ t / (t @ t))
        return self.rescaled(s)
