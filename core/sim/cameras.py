"""Simulated cameras: every camera type of the generic-imaging spec, with exact rays.

    from core.sim import make_camera, CAMERA_TYPES
    cam = make_camera("spherical", image_size=(640, 480), seed=3)
    o, d = cam.unproject(pixels)        # exact rays (ray tracing for mirrors)
    px = cam.project(points)            # closed form, or by search; NaN if not imaged
    camera_geometry(cam)                # {"kind": ..., "center": ...} / axis

Types (:data:`CAMERA_TYPES`) and their true kind (spec §1, Table 6.4):

============================  ======================================================  ==========
type                          camera                                                  kind
============================  ======================================================  ==========
``pinhole``                   :class:`~core.models.PinholeModel`, mild Brown distortion central
``fisheye``                   :class:`~core.models.FisheyeModel`, ~equidistant, 200°   central
``parabolic``                 :class:`~core.models.UnifiedModel`, ξ = 1                central
``hyperbolic``                :class:`~core.models.UnifiedModel`, ξ = 0.8              central
``spherical``                 :class:`MirrorCamera`: sphere (radius 1) seen by a       axial
                              pinhole 3 units away, 10° off the mirror (cap) axis
``spherical-axial``           the same pinhole on the cap axis                         axial
``hyperbolic-offaxis``        :class:`MirrorCamera`: hyperboloid, pinhole shifted      noncentral
                              off the outer focus, across the axis
``stereo``                    :class:`MultiPinholeCamera`: 2 pinholes, left/right      axial
                              halves of the image
``rig``                       :class:`MultiPinholeCamera`: 3 pinholes, non-collinear   noncentral
                              centres, three vertical tiles
``pushbroom``                 :class:`PushbroomCamera`: linear pushbroom               axial
============================  ======================================================  ==========

Two kinds differ from a naive reading of the type names, and the geometry decides:
a sphere seen by any pinhole is *axial* (every reflected ray lies in the plane of
the pinhole, the sphere centre and the mirror point, so it meets the line through
the pinhole and the sphere centre), wherever the pinhole is; a linear pushbroom
is *axial* too (every ray starts on the trajectory line). The non-central types are
``hyperbolic-offaxis`` and ``rig``.

Lengths are in target units; the defaults suit targets about 10 units across
seen from 10–25 units (stereo baseline 1, rig spacing ~2, sphere radius 1,
pushbroom track 16). ``seed`` perturbs the nominal parameters slightly (a
different but equally valid camera per seed); ``seed=None`` gives the nominal one.

The camera classes here are registered models (``to_dict`` / ``model_from_dict``
round-trip exactly). Their ``kind`` is derived from the geometry; central ones
expose ``center`` (3,), axial ones ``axis_point`` and ``axis_dir`` (3,).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np
from scipy.spatial import cKDTree

from core.geometry import rotation_about
from core.models import FisheyeModel, PinholeModel, UnifiedModel
from core.models.base import (CameraModel, ModelError, as_points, check_finite, check_image_size,
                              normalize, register)
from core.models.generic import search_project

CAMERA_TYPES = ("pinhole", "fisheye", "parabolic", "hyperbolic", "spherical", "spherical-axial",
                "hyperbolic-offaxis", "stereo", "rig", "pushbroom")


# --- small geometry helpers -------------------------------------------------------------
def look_at(center, target, up=(0.0, -1.0, 0.0)) -> np.ndarray:
    """(3, 3) rotation whose columns are a camera's x, y, z axes in the model frame.

    The camera at ``center`` looks at ``target`` (its z axis); its image up (-y) is as
    close as possible to ``up`` (any perpendicular direction if ``up`` is along z).
    """
    z = normalize(np.asarray(target, float) - np.asarray(center, float))
    down = -normalize(np.asarray(up, float))
    y = down - (down @ z) * z
    if np.linalg.norm(y) < 1e-6:
        alt = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        y = alt - (alt @ z) * z
    y = normalize(y)
    return np.column_stack([np.cross(y, z), y, z])


def _vec3(name: str, v) -> tuple[float, float, float]:
    a = np.asarray(v, float).reshape(-1)
    if a.shape != (3,) or not np.isfinite(a).all():
        raise ModelError(f"{name} must be 3 finite numbers, got {v!r}")
    return tuple(float(x) for x in a)


def _rot9(name: str, v) -> tuple[float, ...]:
    a = np.asarray(v, float).reshape(-1)
    if a.shape != (9,) or not np.isfinite(a).all():
        raise ModelError(f"{name} must be a 3x3 rotation")
    R = a.reshape(3, 3)
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
        raise ModelError(f"{name} must be a proper rotation matrix")
    return tuple(float(x) for x in a)


def _pixel_rays(pixels: np.ndarray, fx, fy, cx, cy) -> np.ndarray:
    """(N, 3) unit directions, camera frame, of an ideal pinhole."""
    return normalize(np.column_stack([(pixels[:, 0] - cx) / fx, (pixels[:, 1] - cy) / fy,
                                      np.ones(len(pixels))]))


def _lines_kind(points: np.ndarray, tol: float = 1e-9):
    """Kind of a set of centres: ("central", c) / ("axial", (p, e)) / ("noncentral", None)."""
    c = points.mean(axis=0)
    dev = points - c
    if np.abs(dev).max() <= tol * max(1.0, np.abs(points).max()):
        return "central", c
    _, s, vt = np.linalg.svd(dev)
    if len(s) < 2 or s[1] <= tol * max(1.0, s[0]):
        return "axial", (c, vt[0])
    return "noncentral", None


class _SimCamera(CameraModel):
    """Shared behaviour: geometry attributes, project-by-search over an exact ray map."""

    @property
    def center(self):
        return None

    @property
    def axis_point(self):
        return None

    @property
    def axis_dir(self):
        return None

    @cached_property
    def _lookup(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, cKDTree]:
        """Rays on a grid of pixels (every ~4 px) as start points for the search."""
        w, h = self.image_size
        step = max(2.0, min(w, h) / 120.0)
        uu, vv = np.meshgrid(np.arange(0.0, w - 0.5, step), np.arange(0.0, h - 0.5, step))
        px = np.column_stack([uu.ravel(), vv.ravel()])
        o, d = self.unproject(px)
        ok = np.isfinite(d).all(axis=1)
        return px[ok], o[ok], d[ok], cKDTree(d[ok])

    def _search_project(self, points: np.ndarray, k: int = 16) -> np.ndarray:
        X = as_points(points, 3, "points")
        px, o, d, tree = self._lookup
        start = np.full((len(X), 2), np.nan)
        fin = np.isfinite(X).all(axis=1)
        if fin.any() and len(px):
            Xf = X[fin]
            ref = o.mean(axis=0)
            kk = min(k, len(px))
            _, idx = tree.query(normalize(Xf - ref), k=kk)
            idx = idx.reshape(len(Xf), kk)
            err = np.linalg.norm(normalize(Xf[:, None, :] - o[idx]) - d[idx], axis=2)
            start[fin] = px[idx[np.arange(len(Xf)), np.argmin(err, axis=1)]]
        return search_project(self.unproject, X, start, tol=1e-9)


# --- catadioptric: a mirror of revolution seen by a pinhole -------------------------------
MIRRORS = ("sphere", "hyperboloid")


@register
@dataclass(frozen=True, eq=False)
class MirrorCamera(_SimCamera):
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
        set_(self, "cam_center", _vec3("cam_center", self.cam_center))
        set_(self, "cam_rotation", _rot9("cam_rotation", self.cam_rotation))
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
        v = _pixel_rays(p[ok], self.fx, self.fy, self.cx, self.cy) @ R.T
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


# --- several pinholes in tiles of one image ----------------------------------------------
@register
@dataclass(frozen=True, eq=False)
class MultiPinholeCamera(_SimCamera):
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
        set_(self, "centers", tuple(_vec3(f"center {i}", c) for i, c in enumerate(self.centers)))
        set_(self, "rotations", tuple(_rot9(f"rotation {i}", r)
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
        kind, _ = _lines_kind(np.array(self.centers))
        set_(self, "kind", kind)

    @property
    def center(self):
        k, g = _lines_kind(np.array(self.centers))
        return g if k == "central" else None

    @property
    def axis_point(self):
        k, g = _lines_kind(np.array(self.centers))
        return g[0] if k == "axial" else None

    @property
    def axis_dir(self):
        k, g = _lines_kind(np.array(self.centers))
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
                d[m] = _pixel_rays(p[m] - [u0, v0], fx, fy, cx, cy) @ R.T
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


# --- linear pushbroom -------------------------------------------------------------------
@register
@dataclass(frozen=True, eq=False)
class PushbroomCamera(_SimCamera):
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
        set_(self, "start", _vec3("start", self.start))
        set_(self, "step", _vec3("step", self.step))
        set_(self, "rotation", _rot9("rotation", self.rotation))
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


# --- geometry of any camera ---------------------------------------------------------------
def camera_geometry(camera: CameraModel) -> dict:
    """The true ray geometry: ``{"kind", "center"}`` (central), ``{"kind", "axis_point",
    "axis_dir"}`` (axial) or ``{"kind"}``; arrays (3,). Parametric central models
    (camera frame) have their centre at the origin."""
    kind = camera.kind
    out: dict = {"kind": kind}
    if kind == "central":
        c = getattr(camera, "center", None)
        out["center"] = np.zeros(3) if c is None else np.asarray(c, float)
    elif kind == "axial":
        out["axis_point"] = np.asarray(camera.axis_point, float)
        out["axis_dir"] = normalize(np.asarray(camera.axis_dir, float))
    return out


# --- the factory -----------------------------------------------------------------------------
def make_camera(type: str, image_size=(640, 480), seed=None, **opts) -> CameraModel:
    """A simulated camera of one of :data:`CAMERA_TYPES`.

    image_size: (width, height) px. seed: None → nominal parameters; an int →
    slightly perturbed ones (focal lengths ±3 %, principal point ±1 % of the size,
    distortion, geometry). opts override the defaults:

    * pinhole: ``fov_deg`` (horizontal, 70), ``k1`` (-0.05), ``k2`` (0.01), ``p1``, ``p2``, ``k3``;
    * fisheye: ``fov_deg`` (200; the image circle's diameter is 96 % of the height), ``k1`` (0.01);
    * parabolic / hyperbolic: ``xi`` (1 / 0.8), ``fov_deg`` (220; imaged on 96 % of the height);
    * spherical, spherical-axial: ``radius`` (1), ``distance`` (3), ``rim_deg`` (55),
      ``offaxis_deg`` (10 for spherical, 0 for spherical-axial);
    * hyperbolic-offaxis: ``a`` (1), ``b`` (1), ``rim`` (2), ``offset`` ((0.05, 0.02, 0));
    * stereo: ``baseline`` (1), ``fov_deg`` (60 per camera);
    * rig: ``spacing`` (2), ``fov_deg`` (60 per camera);
    * pushbroom: ``length`` (16, the track), ``fov_deg`` (50, along a column),
      ``squint_deg`` (0: the track's angle to the imaged plane's normal, towards the
      viewing direction).
    """
    if type not in CAMERA_TYPES:
        raise ValueError(f"unknown camera type {type!r}; known: {', '.join(CAMERA_TYPES)}")
    w, h = check_image_size(image_size)
    rng = np.random.default_rng(seed) if seed is not None else None

    def jit(x: float, rel: float) -> float:
        return float(x * (1 + rel * rng.uniform(-1, 1))) if rng is not None else float(x)

    def pp() -> tuple[float, float]:
        cx, cy = (w - 1) / 2, (h - 1) / 2
        if rng is None:
            return cx, cy
        return float(cx + 0.01 * w * rng.uniform(-1, 1)), float(cy + 0.01 * h * rng.uniform(-1, 1))

    def opt(name, default):
        return opts.pop(name, default)

    if type == "pinhole":
        f = jit(w / 2 / math.tan(math.radians(opt("fov_deg", 70.0)) / 2), 0.03)
        cx, cy = pp()
        cam = PinholeModel(fx=f, fy=jit(f, 0.005), cx=cx, cy=cy, k1=jit(opt("k1", -0.05), 0.3),
                           k2=jit(opt("k2", 0.01), 0.3), p1=opt("p1", 0.0), p2=opt("p2", 0.0),
                           k3=opt("k3", 0.0), image_size=(w, h))
    elif type == "fisheye":
        th = math.radians(opt("fov_deg", 200.0)) / 2
        k1 = jit(opt("k1", 0.01), 0.3)
        f = jit(0.48 * h / (th * (1 + k1 * th * th)), 0.03)
        cx, cy = pp()
        cam = FisheyeModel(fx=f, fy=jit(f, 0.005), cx=cx, cy=cy, k1=k1, theta_max=th,
                           image_size=(w, h))
    elif type in ("parabolic", "hyperbolic"):
        xi = float(opt("xi", 1.0 if type == "parabolic" else 0.8))
        th = math.radians(opt("fov_deg", 220.0)) / 2
        if math.cos(th) <= -min(xi, 1 / xi if xi > 0 else math.inf):
            raise ValueError(f"fov_deg too wide for xi={xi}")
        f = jit(0.48 * h * (math.cos(th) + xi) / math.sin(th), 0.03)
        cx, cy = pp()
        cam = UnifiedModel(xi=xi, fx=f, fy=jit(f, 0.005), cx=cx, cy=cy, image_size=(w, h))
    elif type in ("spherical", "spherical-axial"):
        rad = float(opt("radius", 1.0))
        dist = jit(opt("distance", 3.0) * rad, 0.03)
        rim = math.radians(opt("rim_deg", 55.0))
        off = math.radians(opt("offaxis_deg", 10.0 if type == "spherical" else 0.0))
        if type == "spherical" and rng is not None:
            off *= 1 + 0.2 * rng.uniform(-1, 1)
        C = dist * np.array([math.sin(off), 0.0, -math.cos(off)])
        R = look_at(C, np.zeros(3), up=(0.0, -1.0, 0.0))
        # the sphere's image (disc of angular radius asin(r/D)) fills 96 % of the height
        f = jit(0.48 * h / math.tan(math.asin(rad / dist)), 0.02)
        cx, cy = pp()
        cam = MirrorCamera("sphere", rad, 0.0, rim, f, f, cx, cy, C, R.ravel(), (w, h))
    elif type == "hyperbolic-offaxis":
        a, b = float(opt("a", 1.0)), float(opt("b", 1.0))
        rim = float(opt("rim", 2.0))
        c = math.hypot(a, b)
        off = np.array(opt("offset", (0.05, 0.02, 0.0)), float)
        if rng is not None:
            off = off * (1 + 0.2 * rng.uniform(-1, 1, 3))
        C = np.array([0.0, 0.0, -2 * c]) + off
        R = look_at(C, C + [0.0, 0.0, 1.0], up=(0.0, -1.0, 0.0))
        z_rim = -c + a * math.sqrt(1 + (rim / b) ** 2)
        f = jit(0.48 * h / (rim / (z_rim + 2 * c)), 0.02)
        cx, cy = pp()
        cam = MirrorCamera("hyperboloid", a, b, rim, f, f, cx, cy, C, R.ravel(), (w, h))
    elif type == "stereo":
        base = jit(opt("baseline", 1.0), 0.05)
        tw = w // 2
        f = jit(tw / 2 / math.tan(math.radians(opt("fov_deg", 60.0)) / 2), 0.03)
        toe = math.radians(jit(4.0, 0.3))                     # slight toe-in
        intr, tiles, Cs, Rs = [], [], [], []
        for j, side in enumerate((-1.0, 1.0)):
            intr.append((jit(f, 0.01), jit(f, 0.01), (tw - 1) / 2, (h - 1) / 2))
            tiles.append((j * tw, 0, tw, h))
            Cs.append((0.5 * side * base, 0.0, 0.0))
            Rs.append(rotation_about((0, 1, 0), -side * toe).ravel())
        cam = MultiPinholeCamera(tuple(intr), tuple(Cs), tuple(Rs), tuple(tiles), (w, h))
    elif type == "rig":
        sp = float(opt("spacing", 2.0))
        tw = w // 3
        f = tw / 2 / math.tan(math.radians(opt("fov_deg", 60.0)) / 2)
        Cs = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, -0.45, 0.15]]) * sp
        yaws = np.radians([12.0, -12.0, 0.0])
        pitches = np.radians([0.0, 0.0, 10.0])
        if rng is not None:
            Cs = Cs + 0.05 * sp * rng.uniform(-1, 1, Cs.shape)
            yaws = yaws + np.radians(3.0) * rng.uniform(-1, 1, 3)
        intr, tiles, Rs = [], [], []
        for j in range(3):
            intr.append((jit(f, 0.03), jit(f, 0.03), (tw - 1) / 2, (h - 1) / 2))
            tiles.append((j * tw, 0, tw, h))
            Rs.append((rotation_about((0, 1, 0), yaws[j]) @ rotation_about((1, 0, 0), pitches[j])).ravel())
        cam = MultiPinholeCamera(tuple(intr), tuple(map(tuple, Cs)), tuple(Rs), tuple(tiles), (w, h))
    else:  # pushbroom
        length = jit(opt("length", 16.0), 0.03)
        fy = jit(h / 2 / math.tan(math.radians(opt("fov_deg", 50.0)) / 2), 0.03)
        cy = pp()[1]
        sq = math.radians(opt("squint_deg", 0.0))
        step = np.array([math.cos(sq), 0.0, math.sin(sq)]) * length / w
        cam = PushbroomCamera(fy, cy, tuple(-step * w / 2), tuple(step),
                              tuple(np.eye(3).ravel()), (w, h))
    if opts:
        raise ValueError(f"camera type {type!r} has no option(s) {', '.join(sorted(opts))}")
    return cam
