"""A linear pushbroom camera: column u is a 1D perspective camera moved along a line.

The ray of pixel (u, v) starts at ``start + u · step`` with direction
``R (0, (v − cy)/fy, 1)`` normalised (model frame, target units): its rays all meet the
trajectory, so the camera is axial.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from core.models.base import (ModelError, as_points, check_finite, check_image_size, normalize,
                              register)

from .simcamera import SimCamera, rot9, vec3


# --- linear pushbroom -------------------------------------------------------------------
@register
@dataclass(frozen=True, eq=False)
class PushbroomCamera(SimCamera):
    """Linear pushbroom: column u is a 1D perspective camera at ``start + u · step``.

    rotation (9,): the sensor's x, y, z axes as columns, row-major, in the model frame;
    each column images the plane spanned by its y and z axes: the ray of pixel (u, v)
    starts at ``start + u step`` with direction ``R (0, (v - cy)/fy, 1)`` (normalised).
    ``step`` must not lie in that plane (it is usually along the x axis).
    kind: axial — every ray meets the trajectory line (``axis_point = start``,
    ``axis_dir = step/|step|``).
    """

    name: ClassVar[str] = "sim-pushbroom"

    fy: float
    cy: float
    start: tuple[float, float, float]
    step: tuple[float, float, float]
    rotation: tuple[float, ...]
    image_size: tuple[int, int]
    kind: ClassVar[str] = "axial"

    def __post_init__(self):
        set_ = object.__setattr__
        check_finite(fy=self.fy, cy=self.cy)
        set_(self, "fy", float(self.fy))
        set_(self, "cy", float(self.cy))
        if self.fy <= 0:
            raise ModelError("pushbroom focal length fy must be positive")
        set_(self, "start", vec3("start", self.start))
        set_(self, "step", vec3("step", self.step))
        set_(self, "rotation", rot9("rotation", self.rotation))
        set_(self, "image_size", check_image_size(self.image_size))
        R = np.array(self.rotation).reshape(3, 3)
        s = np.array(self.step)
        if abs(s @ R[:, 0]) <= 1e-9 * max(np.linalg.norm(s), 1e-300):
            raise ModelError("pushbroom step must leave the plane imaged by a column")

    @property
    def axis_point(self):
        return np.array(self.start)

    @property
    def axis_dir(self):
        return normalize(np.array(self.step))

    def unproject(self, pixels):
        p = as_points(pixels, 2, "pixels")
        o = np.full((len(p), 3), np.nan)
        d = np.full((len(p), 3), np.nan)
        ok = self.in_image(p)
        R = np.array(self.rotation).reshape(3, 3)
        q = p[ok]
        o[ok] = np.array(self.start) + q[:, :1] * np.array(self.step)
        d[ok] = normalize(np.column_stack([np.zeros(len(q)), (q[:, 1] - self.cy) / self.fy,
                                           np.ones(len(q))])) @ R.T
        return o, d

    def project(self, points):
        X = as_points(points, 3, "points")
        R = np.array(self.rotation).reshape(3, 3)
        s, s0 = np.array(self.step), np.array(self.start)
        u = ((X - s0) @ R[:, 0]) / (s @ R[:, 0])
        Xc = (X - s0 - u[:, None] * s) @ R
        with np.errstate(invalid="ignore", divide="ignore"):
            v = self.fy * Xc[:, 1] / Xc[:, 2] + self.cy
        px = np.column_stack([u, v])
        bad = ~((Xc[:, 2] > 0) & self.in_image(px))
        px[bad] = np.nan
        return px

    def to_dict(self) -> dict:
        return {"model": self.name, "fy": self.fy, "cy": self.cy, "start": list(self.start),
                "step": list(self.step), "rotation": list(self.rotation),
                "image_size": list(self.image_size)}

    @classmethod
    def from_dict(cls, d: dict) -> "PushbroomCamera":
        try:
            return cls(**{k: d[k] for k in ("fy", "cy", "start", "step", "rotation",
                                            "image_size")})
        except KeyError as e:
            raise ModelError(f"{cls.name} description lacks {e.args[0]}") from None
