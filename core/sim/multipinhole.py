"""Several ideal pinholes imaging into their own tiles of one image (stereo pairs, rigs).

Each camera's pixels are in its tile's own coordinates; centres (3,) and rotations
(columns = the camera's axes) in the model frame (target units).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from core.models.base import ModelError, as_points, check_image_size, register

from .simcamera import SimCamera, lines_kind, pixel_rays, rot9, vec3


# --- several pinholes in tiles of one image ----------------------------------------------
@register
@dataclass(frozen=True, eq=False)
class MultiPinholeCamera(SimCamera):
    """Several ideal pinholes, each imaging into its own rectangle (tile) of one image.

    intrinsics: per camera (fx, fy, cx, cy), px, in the tile's own pixel coordinates;
    centers: per camera (3,); rotations: per camera (9,) = its axes as columns, row-major;
    tiles: per camera (u0, v0, width, height) px: tile pixel (i, j) is image pixel
    (u0 + i, v0 + j). Tiles must not overlap.

    ``unproject`` uses the tile's camera (NaN outside every tile). A point seen by
    several cameras has several images: :meth:`project_all` returns them all,
    ``project`` the one of the lowest-numbered camera.
    kind: from the centres — one point: central; collinear: axial (the line); else
    noncentral.
    """

    name: ClassVar[str] = "sim-multi-pinhole"

    intrinsics: tuple
    centers: tuple
    rotations: tuple
    tiles: tuple
    image_size: tuple[int, int]

    def __post_init__(self):
        set_ = object.__setattr__
        n = len(self.intrinsics)
        if n < 1 or not (len(self.centers) == len(self.rotations) == len(self.tiles) == n):
            raise ModelError("intrinsics, centers, rotations and tiles must list the same cameras")
        intr = []
        for i, k in enumerate(self.intrinsics):
            a = np.asarray(k, float).reshape(-1)
            if a.shape != (4,) or not np.isfinite(a).all() or a[0] <= 0 or a[1] <= 0:
                raise ModelError(f"camera {i}: intrinsics must be (fx > 0, fy > 0, cx, cy)")
            intr.append(tuple(float(x) for x in a))
        set_(self, "intrinsics", tuple(intr))
        set_(self, "centers", tuple(vec3(f"center {i}", c) for i, c in enumerate(self.centers)))
        set_(self, "rotations", tuple(rot9(f"rotation {i}", r)
                                      for i, r in enumerate(self.rotations)))
        set_(self, "image_size", check_image_size(self.image_size))
        tiles = []
        w, h = self.image_size
        for i, tl in enumerate(self.tiles):
            a = np.asarray(tl, float).reshape(-1)
            if (a.shape != (4,) or not np.all(a == np.round(a)) or a[2] <= 0 or a[3] <= 0
                    or a[0] < 0 or a[1] < 0 or a[0] + a[2] > w or a[1] + a[3] > h):
                raise ModelError(f"camera {i}: tile must be integer (u0, v0, w, h) inside the image")
            tiles.append(tuple(int(x) for x in a))
        for i in range(n):
            for j in range(i):
                a, b = tiles[i], tiles[j]
                if a[0] < b[0] + b[2] and b[0] < a[0] + a[2] and a[1] < b[1] + b[3] and b[1] < a[1] + a[3]:
                    raise ModelError(f"tiles {j} and {i} overlap")
        set_(self, "tiles", tuple(tiles))
        kind, _ = lines_kind(np.array(self.centers))
        set_(self, "kind", kind)

    @property
    def center(self):
        k, g = lines_kind(np.array(self.centers))
        return g if k == "central" else None

    @property
    def axis_point(self):
        k, g = lines_kind(np.array(self.centers))
        return g[0] if k == "axial" else None

    @property
    def axis_dir(self):
        k, g = lines_kind(np.array(self.centers))
        return g[1] if k == "axial" else None

    def tile_of(self, pixels) -> np.ndarray:
        """(N,) index of the camera whose tile contains each pixel, -1 for none."""
        p = as_points(pixels, 2, "pixels")
        out = np.full(len(p), -1)
        for j, (u0, v0, w, h) in enumerate(self.tiles):
            m = ((p[:, 0] >= u0 - 0.5) & (p[:, 0] < u0 + w - 0.5)
                 & (p[:, 1] >= v0 - 0.5) & (p[:, 1] < v0 + h - 0.5))
            out[m] = j
        return out

    def unproject(self, pixels):
        p = as_points(pixels, 2, "pixels")
        o = np.full((len(p), 3), np.nan)
        d = np.full((len(p), 3), np.nan)
        tile = self.tile_of(p)
        for j, ((fx, fy, cx, cy), (u0, v0, _, _)) in enumerate(zip(self.intrinsics, self.tiles)):
            m = tile == j
            if m.any():
                R = np.array(self.rotations[j]).reshape(3, 3)
                d[m] = pixel_rays(p[m] - [u0, v0], fx, fy, cx, cy) @ R.T
                o[m] = self.centers[j]
        return o, d

    def project_all(self, points) -> np.ndarray:
        """(N, J, 2): the image of each point in each camera's tile, NaN where not seen."""
        X = as_points(points, 3, "points")
        out = np.full((len(X), len(self.tiles), 2), np.nan)
        for j, ((fx, fy, cx, cy), (u0, v0, w, h)) in enumerate(zip(self.intrinsics, self.tiles)):
            R = np.array(self.rotations[j]).reshape(3, 3)
            Xc = (X - self.centers[j]) @ R
            with np.errstate(invalid="ignore", divide="ignore"):
                px = np.column_stack([fx * Xc[:, 0] / Xc[:, 2] + cx, fy * Xc[:, 1] / Xc[:, 2] + cy])
            ok = ((Xc[:, 2] > 0) & (px[:, 0] >= -0.5) & (px[:, 0] < w - 0.5)
                  & (px[:, 1] >= -0.5) & (px[:, 1] < h - 0.5))
            out[ok, j] = px[ok] + [u0, v0]
        return out

    def project(self, points):
        allp = self.project_all(points)
        out = np.full((allp.shape[0], 2), np.nan)
        for j in range(allp.shape[1] - 1, -1, -1):
            m = np.isfinite(allp[:, j]).all(axis=1)
            out[m] = allp[m, j]
        return out

    def to_dict(self) -> dict:
        return {"model": self.name, "intrinsics": [list(k) for k in self.intrinsics],
                "centers": [list(c) for c in self.centers],
                "rotations": [list(r) for r in self.rotations],
                "tiles": [list(t) for t in self.tiles], "image_size": list(self.image_size)}

    @classmethod
    def from_dict(cls, d: dict) -> "MultiPinholeCamera":
        try:
            return cls(**{k: d[k] for k in ("intrinsics", "centers", "rotations", "tiles",
                                            "image_size")})
        except KeyError as e:
            raise ModelError(f"{cls.name} description lacks {e.args[0]}") from None
