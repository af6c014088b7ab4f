"""A catadioptric camera: a mirror of revolution (sphere or hyperboloid) seen by a pinhole.

Rays are traced exactly: each pixel's pinhole ray is reflected at its first hit on the
mirror; the reflected ray starts at the mirror point. Frames: the mirror's axis is z
of the model frame (target units); the pinhole's rotation columns are its axes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from core.models.base import (ModelError, as_points, check_finite, check_image_size, normalize,
                              register)

from .simcamera import SimCamera, pixel_rays, rot9, vec3


# --- catadioptric: a mirror of revolution seen by a pinhole -------------------------------
MIRRORS = ("sphere", "hyperboloid")


@register
@dataclass(frozen=True, eq=False)
class MirrorCamera(SimCamera):
    """A pinhole looking at a convex mirror of revolution about the z axis (ray traced).

    Model frame = mirror frame. Mirrors:

    * ``"sphere"``: centre at the origin, radius ``a``; the mirror is the cap of
      points at most ``rim`` rad from the -z axis (the cap axis points at -z);
    * ``"hyperboloid"``: the sheet ``(z + c)²/a² - (x² + y²)/b² = 1``, ``z > -c``,
      with ``c = √(a² + b²)``: inner focus (the single viewpoint) at the origin, outer
      focus at ``(0, 0, -2c)``; the mirror is the part within radius ``rim`` of the axis.

    The pinhole: ideal (no distortion) intrinsics fx, fy, cx, cy (px), centre
    ``cam_center`` (3,), orientation ``cam_rotation`` (9,) = its x, y, z axes as
    columns, row-major, in the mirror frame.

    ``unproject``: camera ray v → first hit M on the mirror → normal n → reflected
    direction r = v - 2 (v·n) n; world ray (M, r). NaN for pixels outside the image,
    rays missing the mirror or hitting it outside the rim.
    ``project``: search (Levenberg–Marquardt on the pixel) from the nearest ray of a
    lookup table; NaN when no mirror point reflects the point into the pinhole.
    Occlusion by the pinhole itself is not modelled.

    kind: sphere → axial (axis through the pinhole and the sphere centre);
    hyperboloid → central (pinhole at the outer focus; centre = inner focus),
    axial (pinhole on the mirror axis; axis = z) or noncentral.
    """

    name: ClassVar[str] = "sim-mirror"

    mirror: str
    a: float
    b: float
    rim: float
    fx: float
    fy: float
    cx: float
    cy: float
    cam_center: tuple[float, float, float]
    cam_rotation: tuple[float, ...]
    image_size: tuple[int, int]

    def __post_init__(self):
        set_ = object.__setattr__
        if self.mirror not in MIRRORS:
            raise ModelError(f"mirror must be one of {', '.join(MIRRORS)}, got {self.mirror!r}")
        check_finite(a=self.a, b=self.b, rim=self.rim, fx=self.fx, fy=self.fy, cx=self.cx,
                     cy=self.cy)
        for k in ("a", "b", "rim", "fx", "fy", "cx", "cy"):
            set_(self, k, float(getattr(self, k)))
        if self.a <= 0 or self.fx <= 0 or self.fy <= 0 or self.rim <= 0:
            raise ModelError("mirror size a, rim and focal lengths must be positive")
        if self.mirror == "hyperboloid" and self.b <= 0:
            raise ModelError("hyperboloid semi-axis b must be positive")
        if self.mirror == "sphere" and self.rim >= math.pi:
            raise ModelError("sphere cap rim must be below pi rad")
        set_(self, "cam_center", vec3("cam_center", self.cam_center))
        set_(self, "cam_rotation", rot9("cam_rotation", self.cam_rotation))
        set_(self, "image_size", check_image_size(self.image_size))
        C = np.array(self.cam_center)
        if self.mirror == "sphere":
            if np.linalg.norm(C) <= self.a:
                raise ModelError("the pinhole must be outside the spherical mirror")
            set_(self, "kind", "axial")
        else:
            c = self.focal_distance
            if np.hypot(C[0], C[1]) <= 1e-12 * c:
                set_(self, "kind", "central" if abs(C[2] + 2 * c) <= 1e-12 * c else "axial")
            else:
                set_(self, "kind", "noncentral")

    @property
    def focal_distance(self) -> float:
        """Hyperboloid: c = √(a² + b²), half the distance between the foci."""
        return math.hypot(self.a, self.b)

    @property
    def center(self):
        return np.zeros(3) if self.kind == "central" else None

    @property
    def axis_point(self):
        if self.kind != "axial":
            return None
        return np.array(self.cam_center) if self.mirror == "sphere" else np.zeros(3)

    @property
    def axis_dir(self):
        if self.kind != "axial":
            return None
        if self.mirror == "sphere":
            return normalize(-np.array(self.cam_center))
        return np.array([0.0, 0.0, 1.0])

    def unproject(self, pixels):
        p = as_points(pixels, 2, "pixels")
        o = np.full((len(p), 3), np.nan)
        d = np.full((len(p), 3), np.nan)
        ok = self.in_image(p)
        if not ok.any():
            return o, d
        R = np.array(self.cam_rotation).reshape(3, 3)
        C = np.array(self.cam_center)
        v = pixel_rays(p[ok], self.fx, self.fy, self.cx, self.cy) @ R.T
        M, n = self._hit(C, v)
        r = v - 2.0 * np.einsum("ij,ij->i", v, n)[:, None] * n
        o[ok], d[ok] = M, normalize(r)
        return o, d

    def _hit(self, C: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First mirror point M (N, 3) on rays C + λ v and unit normals n there; NaN: miss."""
        with np.errstate(invalid="ignore"):
            if self.mirror == "sphere":
                b = v @ C
                disc = b * b - (C @ C - self.a ** 2)
                lam = -b - np.sqrt(disc)
                M = C + lam[:, None] * v
                good = (disc > 0) & (lam > 0) & (-M[:, 2] / self.a >= math.cos(self.rim))
                n = M / self.a
            else:
                a2, b2, c = self.a ** 2, self.b ** 2, self.focal_distance
                w = C + np.array([0.0, 0.0, c])                     # relative to the hyperbola centre
                A = v[:, 2] ** 2 / a2 - (v[:, 0] ** 2 + v[:, 1] ** 2) / b2
                B = 2 * (w[2] * v[:, 2] / a2 - (w[0] * v[:, 0] + w[1] * v[:, 1]) / b2)
                Cc = w[2] ** 2 / a2 - (w[0] ** 2 + w[1] ** 2) / b2 - 1.0
                disc = B * B - 4 * A * Cc
                sq = np.sqrt(disc)
                # numerically stable roots of A λ² + B λ + Cc
                q = -0.5 * (B + np.copysign(sq, B))
                with np.errstate(divide="ignore"):
                    r1 = np.where(np.abs(A) > 1e-14, q / A, -Cc / B)
                    r2 = np.where(q != 0, Cc / q, np.nan)
                lam = np.full(len(v), np.nan)
                for root in (np.minimum(r1, r2), np.maximum(r1, r2)):
                    zc = w[2] + root * v[:, 2]
                    take = np.isnan(lam) & (root > 0) & (zc > 0)
                    lam = np.where(take, root, lam)
                M = C + lam[:, None] * v
                zc = M[:, 2] + c
                good = (disc >= 0) & np.isfinite(lam) & (np.hypot(M[:, 0], M[:, 1]) <= self.rim)
                n = normalize(np.column_stack([-M[:, 0] / b2, -M[:, 1] / b2, zc / a2]))
        M[~good] = np.nan
        n[~good] = np.nan
        return M, n

    def project(self, points):
        return self._search_project(points)

    def to_dict(self) -> dict:
        return {"model": self.name, "mirror": self.mirror, "a": self.a, "b": self.b,
                "rim": self.rim, "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "cam_center": list(self.cam_center), "cam_rotation": list(self.cam_rotation),
                "image_size": list(self.image_size)}

    @classmethod
    def from_dict(cls, d: dict) -> "MirrorCamera":
        try:
            return cls(**{k: d[k] for k in ("mirror", "a", "b", "rim", "fx", "fy", "cx", "cy",
                                            "cam_center", "cam_rotation", "image_size")})
        except KeyError as e:
            raise ModelError(f"{cls.name} description lacks {e.args[0]}") from None
