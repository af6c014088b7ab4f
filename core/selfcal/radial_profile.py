"""The recovered cones of a radially symmetric camera, circle by circle (docs/algorithms.md §9.1).

Synopsis::

    prof = Profile.central(radii_px, r)          # d = 1 for every circle
    prof.r_of(rr)                                # (N,) cone radius at image radii rr px
    prof.radius_of(r)                            # inverse (monotone profiles), NaN outside
    prof.slope                                   # (n,) r / d: tangent of each ray's angle
    prof.with_focal(300.0)                       # central: scale so that r ≈ r̆ / 300 near 0

The profile is interpolated between circles by a monotone cubic (PCHIP) through the
origin (r(0) = 0; the vertex d is held constant below the innermost circle); outside
[0, outermost circle] it is NaN: the camera is not calibrated there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import PchipInterpolator

from .errors import SelfCalibrationError


@dataclass(frozen=True)
class Profile:
    """Cones of the distortion circles: radii_px (n,) increasing, r (n,), d (n,) in the
    thesis frame (central: d = 1 and r up to one scale); kind ``central``/``noncentral``."""

    radii_px: np.ndarray
    r: np.ndarray
    d: np.ndarray
    kind: str

    @classmethod
    def central(cls, radii_px, r) -> "Profile":
        return cls(np.asarray(radii_px, float), np.asarray(r, float), np.ones(len(r)), "central")

    @classmethod
    def noncentral(cls, radii_px, rho, d) -> "Profile":
        """From slopes ρ = r / d and vertices d known up to the gauges of §9.3 step 4:
        the reflection z → -z (ρ → -ρ, d → -d) makes most slopes positive, and the
        scale and axial shift put the innermost vertex at d_0 = 1 (d ↦ 1 + (d - d_0) / |d_0|)."""
        rho, d = np.asarray(rho, float), np.asarray(d, float)
        if np.sum(rho) < 0:
            rho, d = -rho, -d
        d = 1.0 + (d - d[0]) / abs(d[0])
        return cls(np.asarray(radii_px, float), rho * d, d, "noncentral")

    @property
    def slope(self) -> np.ndarray:
        """(n,) r / d, the tangent of each circle's ray angle to the axis (up to the
        common scale in the central case)."""
        return self.r / self.d

    def _interp(self, y0: float, y: np.ndarray) -> PchipInterpolator:
        return PchipInterpolator(np.concatenate([[0.0], self.radii_px]), np.concatenate([[y0], y]),
                                 extrapolate=False)

    def r_of(self, radius_px) -> np.ndarray:
        """Cone radius r (N,) at image radii px; NaN outside [0, outermost circle]."""
        return self._interp(0.0, self.r)(np.asarray(radius_px, float))

    def d_of(self, radius_px) -> np.ndarray:
        """Cone vertex d (N,) at image radii px; NaN outside [0, outermost circle]."""
        return self._interp(float(self.d[0]), self.d)(np.asarray(radius_px, float))

    def radius_of(self, r) -> np.ndarray:
        """Image radius px (N,) of cone radius r (the inverse of :meth:`r_of`); NaN outside
        the calibrated range or where the profile is not increasing."""
        rr = np.concatenate([[0.0], self.r])
        if not np.all(np.diff(rr) > 0):
            return np.full(np.shape(r), np.nan)
        return PchipInterpolator(rr, np.concatenate([[0.0], self.radii_px]),
                                 extrapolate=False)(np.asarray(r, float))

    def with_focal(self, focal_px: float, n_inner: int = 3) -> "Profile":
        """Central: the profile scaled so that the innermost ``n_inner`` circles best fit
        r = r̆ / focal_px (the free scale of §9.3 step 5, a "focal length")."""
        if self.kind != "central":
            raise SelfCalibrationError("only a central profile has a free focal scale")
        if not focal_px > 0:
            raise SelfCalibrationError(f"focal length must be positive, got {focal_px}")
        k = min(n_inner, len(self.r))
        target = self.radii_px[:k] / focal_px
        s = float(target @ self.r[:k] / (self.r[:k] @ self.r[:k]))
        return Profile.central(self.radii_px, self.r * s)
