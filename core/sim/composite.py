"""A composite axial camera for the axial-calibration experiment (thesis §6.6.1, E3 (a)).

    from core.sim.composite import SphereComposite
    cam = SphereComposite(offaxis_deg=0.0)          # 640×480: left half perspective, right orthographic
    o, d = cam.unproject(pixels)                    # (N,3) origins on the mirror, (N,3) unit directions

A spherical mirror (radius 1, centre at the origin, cap axis +z) is seen through one
image by two cameras: the left half by the simulator's ``spherical`` camera (a pinhole
3 radii away, ``offaxis_deg`` off the cap axis), the right half by an orthographic camera
looking along the cap axis. With ``offaxis_deg = 0`` every ray meets the cap axis (an
axial camera); moving the pinhole off the axis makes it non-central, by the "disparity"
the experiment sweeps. Only ``image_size`` and ``unproject`` are provided — what
:func:`core.sim.observe_dense` needs; there is no ``project``.
"""
from __future__ import annotations

import numpy as np

from .cameras import make_camera


class SphereComposite:
    """Perspective (left half) + orthographic (right half) views of a unit spherical mirror.

    offaxis_deg: angle of the perspective pinhole off the cap axis (degrees);
    size: (width, height) of the whole image in pixels. Rays leave the mirror surface:
    origins are mirror points (model frame = the sphere's, units of its radius)."""

    def __init__(self, offaxis_deg: float, size=(640, 480)):
        w, h = size
        self.image_size = (w, h)
        self.half = w // 2
        self.persp = make_camera("spherical", image_size=(self.half, h), offaxis_deg=offaxis_deg)
        self.rim = np.radians(55.0)                      # the mirror cap's half-angle
        self.scale = 2 * np.sin(self.rim) / (0.96 * h)   # orthographic: units per pixel

    def unproject(self, pixels):
        """(origins (N,3), unit directions (N,3)) of pixels (N,2); NaN rows off the mirror."""
        p = np.asarray(pixels, float)
        o = np.full((len(p), 3), np.nan)
        d = np.full((len(p), 3), np.nan)
        left = p[:, 0] < self.half - 0.5
        if left.any():
            o[left], d[left] = self.persp.unproject(p[left])
        right = ~left & (p[:, 0] <= self.image_size[0] - 0.5)
        if right.any():
            q = p[right]
            x = (q[:, 0] - self.half - (self.half - 1) / 2) * self.scale
            y = (q[:, 1] - (self.image_size[1] - 1) / 2) * self.scale
            r2 = x * x + y * y
            hit = r2 < np.sin(self.rim) ** 2
            M = np.column_stack([x, y, -np.sqrt(np.maximum(1 - r2, 0))])
            v = np.array([0.0, 0.0, 1.0])
            r = v - 2 * (M @ v)[:, None] * M
            oo = np.where(hit[:, None], M, np.nan)
            dd = np.where(hit[:, None], r / np.linalg.norm(r, axis=1, keepdims=True), np.nan)
            o[right], d[right] = oo, dd
        return o, d
