"""Wide views of a central camera: cylindrical and equirectangular panoramas, cube maps.

For fields of view a pinhole view cannot hold (≥ 180°: fisheye lenses, catadioptric
cameras). Each output pixel gets a direction in the view frame (x right, y down,
z forward at the view's centre), rotated by the view's orientation ``R`` into the
model's camera frame, and is looked up in the source image with ``project``::

    pano = PanoramaView.make("equirectangular", (2048, 1024), hfov=360, vfov=180)
    table = panorama_map(model, pano)             # cached RemapTable
    img = table.apply(image)
    faces = cube_map(model, image, face=512)      # {"+x": ..., "-z": ...}
    cross = cube_cross(faces)                     # 4x3 layout, one image

Projections (u, v output pixels, centre ``(cx, cy) = ((W-1)/2, (H-1)/2)``):

* ``equirectangular``: longitude ``φ = (u - cx) · hfov/W``, latitude
  ``θ = (v - cy) · vfov/H`` (positive down); direction ``(cos θ sin φ, sin θ, cos θ cos φ)``;
* ``cylindrical``: ``φ`` as above, height ``y = (v - cy) / f`` with ``f = W / hfov`` (rad),
  square pixels, so ``vfov = 2 atan(H / (2 f))``; direction ``(sin φ, y, cos φ)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.models.base import CameraModel

from .maps import DEFAULT_CACHE, DEFAULT_TOL, MapCache, RemapTable, SynthError
from .perspective import PinholeView, _size, direction_map, perspective_map, rotation_ypr

PROJECTIONS = ("equirectangular", "cylindrical")

# cube faces: name -> (yaw, pitch) of the face's view axis, degrees; "+y" looks down
CUBE_FACES = {"+z": (0, 0), "+x": (90, 0), "-z": (180, 0), "-x": (-90, 0),
              "-y": (0, 90), "+y": (0, -90)}


@dataclass(frozen=True)
class PanoramaView:
    """A panorama: projection, size (W, H), hfov and vfov (degrees), orientation R
    (3x3 nested tuple, view frame -> model camera frame). Hashable (a cache key)."""

    projection: str
    size: tuple[int, int]
    hfov: float
    vfov: float
    R: tuple = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    @classmethod
    def make(cls, projection: str, size, hfov: float = 360.0, vfov: float | None = None,
             yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> "PanoramaView":
        """hfov in (0, 360]; vfov in (0, 180] for equirectangular (default: the
        square-pixel value hfov·H/W), derived from hfov for cylindrical (must stay < 180)."""
        if projection not in PROJECTIONS:
            raise SynthError(f"unknown panorama projection {projection!r}; use one of "
                             f"{', '.join(PROJECTIONS)}")
        w, h = _size(size)
        hfov = float(hfov)
        if not 0 < hfov <= 360:
            raise SynthError(f"hfov must be in (0, 360] degrees, got {hfov}")
        if projection == "cylindrical":
            if vfov is not None:
                raise SynthError("a cylindrical panorama's vfov follows from hfov and the size")
            vfov = math.degrees(2 * math.atan(h / 2 / (w / math.radians(hfov))))
        else:
            vfov = hfov * h / w if vfov is None else float(vfov)
            if not 0 < vfov <= 180:
                raise SynthError(f"an equirectangular vfov must be in (0, 180] degrees, got {vfov}")
        R = rotation_ypr(yaw, pitch, roll)
        return cls(projection, (w, h), hfov, vfov, tuple(tuple(float(x) for x in r) for r in R))

    def rays(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Unit directions (N, 3) of output pixels (N,), (N,) in the model's camera frame."""
        w, h = self.size
        phi = (u - (w - 1) / 2.0) * math.radians(self.hfov) / w
        if self.projection == "equirectangular":
            th = (v - (h - 1) / 2.0) * math.radians(self.vfov) / h
            d = np.column_stack([np.cos(th) * np.sin(phi), np.sin(th), np.cos(th) * np.cos(phi)])
        else:
            y = (v - (h - 1) / 2.0) * math.radians(self.hfov) / w
            d = np.column_stack([np.sin(phi), y, np.cos(phi)])
            d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d @ np.array(self.R).T


def panorama_map(model: CameraModel, view: PanoramaView, step: int | None = None,
                 cache: MapCache | None = DEFAULT_CACHE, tol: float = DEFAULT_TOL) -> RemapTable:
    """Remap table of a panorama of a central ``model`` (cached by model, view, step,
    tol; see :func:`core.synth.perspective.perspective_map`)."""
    if cache is None:
        return direction_map(model, view.size, view.rays, step, tol)
    return cache.get(model, ("panorama", view, step, tol),
                     lambda: direction_map(model, view.size, view.rays, step, tol))


def cube_face_views(face: int, yaw: float = 0.0, pitch: float = 0.0,
                    roll: float = 0.0) -> dict[str, PinholeView]:
    """The six 90° pinhole views (face x face px) of a cube map, oriented by
    yaw/pitch/roll as a whole; names ``+x -x +y -y +z -z`` (model camera axes)."""
    base = rotation_ypr(yaw, pitch, roll)
    views = {}
    for name, (fy, fp) in CUBE_FACES.items():
        v = PinholeView.make((face, face), fov=90)
        R = base @ rotation_ypr(fy, fp, 0.0)
        views[name] = PinholeView(v.size, v.fx, v.fy, v.cx, v.cy,
                                  tuple(tuple(float(x) for x in r) for r in R))
    return views


def cube_map(model: CameraModel, image: np.ndarray, face: int = 512,
             interpolation: str = "bilinear", step: int | None = None,
             **orientation) -> dict[str, np.ndarray]:
    """The six faces of a cube map of ``image`` (as :func:`cube_face_views`); each
    face (face, face[, C]) in the image's dtype, black where the model sees nothing."""
    if int(face) <= 0:
        raise SynthError(f"cube face size must be positive, got {face}")
    return {name: perspective_map(model, v, step).apply(image, interpolation)
            for name, v in cube_face_views(int(face), **orientation).items()}


def cube_cross(faces: dict[str, np.ndarray]) -> np.ndarray:
    """Horizontal-cross layout (3 face rows x 4 face columns) of :func:`cube_map` faces:
    row 1 is ``-x +z +x -z`` (left, front, right, back), ``-y`` (up) above ``+z`` and
    ``+y`` (down) below it; empty cells are 0."""
    f = faces["+z"]
    n = f.shape[0]
    out = np.zeros((3 * n, 4 * n) + f.shape[2:], f.dtype)
    for name, (r, c) in {"-y": (0, 1), "-x": (1, 0), "+z": (1, 1), "+x": (1, 2), "-z": (1, 3),
                         "+y": (2, 1)}.items():
        out[r * n:(r + 1) * n, c * n:(c + 1) * n] = faces[name]
    return out
