"""The generic imaging model: a ray field known at calibrated image points.

A :class:`GenericModel` holds one ray per calibrated pixel (docs/algorithms.md §1: the
pixel → ray table) and interpolates smoothly between them::

    model = GenericModel(pixels, origins, directions, image_size=(640, 480),
                         kind="central", center=c)
    o, d = model.unproject(px)        # (M, 2) -> (M, 3), (M, 3); NaN outside the area
    px = model.project(X)             # (M, 3) -> (M, 2); NaN if not imaged

Interpolation
    A Clough–Tocher interpolant (piecewise cubic, C1, exact at the data points)
    over the Delaunay triangulation of the calibrated pixels, of

    * central: the direction only; the origin is ``center``;
    * axial: the position ``s`` where the ray meets the axis (origin =
      ``axis_point + s axis_dir``) and the direction;
    * non-central: the direction and a canonical origin, the point of each ray
      nearest to the point closest to all rays (origins slide freely along a ray,
      so raw origins would not interpolate meaningfully).

    Directions are re-normalised. At a calibrated pixel the interpolated ray is
    the calibrated ray itself (for axial models: provided it meets the axis).

Calibrated area (where the model is defined)
    The union of the Delaunay triangles of the calibrated pixels whose longest
    edge is at most ``max_edge`` pixels. By default ``max_edge`` is 4 times the
    median triangle-edge length, so triangles bridging gaps between sparse
    groups of calibrated points (and sliver triangles along a concave border)
    are excluded. Outside this area ``unproject`` returns NaN rows and
    ``project`` NaN pixels: the model never extrapolates.

Projection
    Both ways minimise ``normalize(X - o(u, v)) - d(u, v)`` (the angle between the ray
    and the direction from its origin to X) over (u, v) with the interpolant's
    analytic gradient (:mod:`._ct`); a point is NaN when the ray found still misses
    it by more than ``project_tol`` radians or lies outside the area.

    * central: an inverse table (:mod:`._inverse`, built on the first projection)
      gives the start, Gauss–Newton refines it; directions with no table node near
      are rejected at once;
    * axial, non-central: :func:`search_project` (Levenberg–Marquardt) from the
      calibrated ray passing closest to the point, then the second and third;
      a point that even the closest misses by far more than neighbouring calibrated
      rays differ is rejected at once.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from ._ct import CTPatches, barycentric_transforms
from ._inverse import STEP_DONE, CentralInverse
from ._search import normalized_with_jacobian, search_project
from .base import KINDS, CameraModel, ModelError, as_points, check_image_size, normalize, register

__all__ = ["GenericModel", "search_project", "closest_point_to_rays", "local_gradients",
           "barycentric_transforms"]

def closest_point_to_rays(origins: np.ndarray, directions: np.ndarray) -> np.ndarray | None:
    """Least-squares point nearest to all lines ``o + λ d``: (3,) or None when ill-posed.

    origins, directions: (N, 3); directions need not be unit.
    """
    d = normalize(directions)
    proj = np.eye(3)[None] - d[:, :, None] * d[:, None, :]          # (N,3,3)
    A = proj.sum(axis=0)
    b = np.einsum("nij,nj->i", proj, origins)
    w = np.linalg.eigvalsh(A)
    if w[0] <= 1e-9 * max(w[-1], 1e-300):
        return None
    return np.linalg.solve(A, b)


def local_gradients(pixels: np.ndarray, values: np.ndarray, k: int = 24) -> np.ndarray:
    """Gradients of a field known at scattered points, by local cubic least squares.

    pixels: (N, 2); values: (N, C). At each point, fit a cubic in (du, dv) through
    the point's own value to its k - 1 nearest neighbours (a quadratic when fewer than
    12 neighbours exist); pseudo-inverse, so degenerate neighbourhoods still give a value.
    Returns (N, C, 2): d value / d(u, v).
    """
    n = len(pixels)
    k = min(k, n)
    _, idx = cKDTree(pixels).query(pixels, k=k)
    idx = idx.reshape(n, k)[:, 1:]                                   # (N, k-1) neighbours
    dx = pixels[idx] - pixels[:, None, :]                            # (N, k-1, 2)
    s = np.abs(dx).max(axis=(1, 2))[:, None] + 1e-300
    x, y = dx[..., 0] / s, dx[..., 1] / s
    cols = [x, y, x * x, x * y, y * y]
    if k - 1 >= 12:
        cols += [x ** 3, x * x * y, x * y * y, y ** 3]
    A = np.stack(cols, axis=-1)                                      # (N, k-1, m)
    b = values[idx] - values[:, None, :]                             # (N, k-1, C)
    coef = np.linalg.pinv(A, rcond=1e-10) @ b                        # (N, m, C)
    return np.stack([coef[:, 0, :], coef[:, 1, :]], axis=-1) / s[:, :, None]


def _floats(value, name: str):
    """A description's array of numbers as float64 (None stays None); ModelError if not."""
    if value is None:
        return None
    try:
        return np.array(value, float)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"{name} must be an array of numbers") from None


def _real(value, name: str, optional: bool = True):
    """A description's number as a float (None stays None if ``optional``); ModelError
    if not one."""
    if value is None and optional:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ModelError(f"{name} must be a number, got {value!r:.40}")
    try:
        return float(value)
    except OverflowError:
        raise ModelError(f"{name} is out of range") from None


@register
@dataclass(frozen=True, eq=False)
class GenericModel(CameraModel):
    """Ray field over the image, known at calibrated pixels (see the module docstring).

    pixels: (N, 2) calibrated image points (u, v) px, N >= 3, not all collinear;
    origins: (N, 3), directions: (N, 3) nonzero (normalised internally), model frame;
    image_size: (width, height) px;
    kind: "central" (``center`` (3,) required), "axial" (``axis_point``, ``axis_dir``
    (3,) required) or "noncentral";
    max_edge: longest allowed triangle edge of the calibrated area, px (None: 4 ×
    the median edge);
    project_tol: largest angle (rad) between a ray and the direction to a point for
    the point to count as imaged by :meth:`project`.
    """

    name: ClassVar[str] = "generic"

    pixels: np.ndarray
    origins: np.ndarray
    directions: np.ndarray
    image_size: tuple[int, int]
    kind: str = "central"
    center: np.ndarray | None = None
    axis_point: np.ndarray | None = None
    axis_dir: np.ndarray | None = None
    max_edge: float | None = None
    project_tol: float = 1e-7

    def __post_init__(self):
        set_ = object.__setattr__
        if self.kind not in KINDS:
            raise ModelError(f"kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        set_(self, "image_size", check_image_size(self.image_size))
        try:
            px = as_points(self.pixels, 2, "pixels").copy()
            o = as_points(self.origins, 3, "origins").copy()
            d = as_points(self.directions, 3, "directions").copy()
        except ModelError as e:
            raise ModelError(str(e)) from None
        if not (len(px) == len(o) == len(d)):
            raise ModelError("pixels, origins and directions must have the same length")
        if len(px) < 3:
            raise ModelError(f"a generic model needs at least 3 calibrated pixels, got {len(px)}")
        for what, a in (("pixels", px), ("origins", o), ("directions", d)):
            if not np.isfinite(a).all():
                raise ModelError(f"{what} must be finite")
        if (np.linalg.norm(d, axis=1) == 0).any():
            raise ModelError("directions must be nonzero")
        if len(np.unique(px, axis=0)) != len(px):
            raise ModelError("calibrated pixels must be distinct")
        for arr in (px, o, d):
            arr.flags.writeable = False
        set_(self, "pixels", px)
        set_(self, "origins", o)
        set_(self, "directions", d)
        for name in ("center", "axis_point", "axis_dir"):
            v = getattr(self, name)
            if v is not None:
                a = np.array(v, float).reshape(-1)
                if a.shape != (3,) or not np.isfinite(a).all():
                    raise ModelError(f"{name} must be 3 finite numbers")
                a.flags.writeable = False
                set_(self, name, a)
        if self.kind == "central" and self.center is None:
            raise ModelError("a central generic model needs center")
        if self.kind == "axial":
            if self.axis_point is None or self.axis_dir is None:
                raise ModelError("an axial generic model needs axis_point and axis_dir")
            if np.linalg.norm(self.axis_dir) == 0:
                raise ModelError("axis_dir must be nonzero")
        if self.max_edge is not None:
            if not (np.isfinite(self.max_edge) and self.max_edge > 0):
                raise ModelError(f"max_edge must be a positive number, got {self.max_edge!r}")
            set_(self, "max_edge", float(self.max_edge))
        if not (np.isfinite(self.project_tol) and self.project_tol > 0):
            raise ModelError(f"project_tol must be positive, got {self.project_tol!r}")
        set_(self, "project_tol", float(self.project_tol))
        try:
            self._tri  # noqa: B018 — builds the triangulation, rejecting degenerate input
        except QhullError:
            raise ModelError("calibrated pixels are degenerate (collinear)") from None

    # --- cached interpolation machinery -------------------------------------------------
    @cached_property
    def _tri(self) -> Delaunay:
        tri = Delaunay(self.pixels)
        # scipy computes the barycentric transforms lazily with one small LAPACK call per
        # triangle, which is pathologically slow with multi-threaded OpenBLAS on a busy
        # machine (seconds for a few hundred triangles); the closed-form 2x2 inverses are
        # the same numbers, computed at once.
        if getattr(tri, "_transform", "absent") is None:
            tri._transform = barycentric_transforms(tri.points, tri.simplices)
        return tri

    @cached_property
    def _edge_limit(self) -> float:
        if self.max_edge is not None:
            return self.max_edge
        s = self._tri.simplices
        e = np.concatenate([np.linalg.norm(self.pixels[s[:, i]] - self.pixels[s[:, (i + 1) % 3]],
                                           axis=1) for i in range(3)])
        return 4.0 * float(np.median(e))

    @cached_property
    def _simplex_ok(self) -> np.ndarray:
        """(T,) bool: triangle belongs to the calibrated area."""
        s = self._tri.simplices
        longest = np.max([np.linalg.norm(self.pixels[s[:, i]] - self.pixels[s[:, (i + 1) % 3]],
                                         axis=1) for i in range(3)], axis=0)
        return longest <= self._edge_limit

    @cached_property
    def _unit_dirs(self) -> np.ndarray:
        return normalize(self.directions)

    @cached_property
    def _ref_point(self) -> np.ndarray:
        """A point among the rays: the centre, an axis point or the least-squares point."""
        if self.kind == "central":
            return self.center
        if self.kind == "axial":
            return self._axis[0] + self._axis[1] * float(np.median(self._axis_s))
        c = closest_point_to_rays(self.origins, self._unit_dirs)
        return self.origins.mean(axis=0) if c is None else c

    @cached_property
    def _axis(self) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.axis_point, float), normalize(np.asarray(self.axis_dir, float))

    @cached_property
    def _axis_s(self) -> np.ndarray:
        """(N,) position along the axis of each ray's point nearest to the axis."""
        a, e = self._axis
        d = self._unit_dirs
        w0 = self.origins - a
        b = d @ e
        denom = np.maximum(1.0 - b * b, 1e-15)
        return (w0 @ e - b * np.einsum("ij,ij->i", d, w0)) / denom

    @cached_property
    def _values(self) -> np.ndarray:
        d = self._unit_dirs
        if self.kind == "central":
            return d
        if self.kind == "axial":
            return np.column_stack([self._axis_s, d])
        c = self._ref_point
        o = self.origins - np.einsum("ij,ij->i", self.origins - c, d)[:, None] * d
        return np.column_stack([o, d])

    @cached_property
    def _interp(self):
        from scipy.interpolate import CloughTocher2DInterpolator   # heavy: on first use

        ip = CloughTocher2DInterpolator(self._tri, self._values, fill_value=np.nan)
        # Replace scipy's curvature-minimising gradient estimate (O(h^2) accurate) by
        # local cubic least-squares fits: an order of magnitude more accurate rays.
        if getattr(ip, "grad", None) is None or ip.grad.shape != (len(self.pixels),
                                                                    self._values.shape[1], 2):
            raise RuntimeError("scipy CloughTocher2DInterpolator lacks the expected 'grad'")
        ip.grad = local_gradients(self.pixels, self._values)
        return ip

    @cached_property
    def _dir_tree(self) -> cKDTree:
        return cKDTree(self._rays_at_nodes[1])

    @cached_property
    def _rays_at_nodes(self) -> tuple[np.ndarray, np.ndarray]:
        return self._rays_from_values(self._values)

    def _rays_from_values(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.kind == "central":
            d = normalize(v)
            return np.broadcast_to(self.center, d.shape).copy(), d
        if self.kind == "axial":
            a, e = self._axis
            return a + v[:, :1] * e, normalize(v[:, 1:4])
        return v[:, :3].copy(), normalize(v[:, 3:6])

    @cached_property
    def _ct(self) -> CTPatches:
        """The interpolant of ``_interp`` with analytic gradients, triangle by triangle."""
        return CTPatches(self._tri, self._values, self._interp.grad)

    @cached_property
    def _inverse(self) -> CentralInverse:
        """Direction → pixel table of a central model (built on its first projection)."""
        return CentralInverse(self)

    def _ray_jacobians(self, pixels: np.ndarray):
        """(origins, unit directions (M, 3), their derivatives d/d(u, v) (M, 3, 2)) at
        pixels (M, 2); NaN outside the calibrated area."""
        n = len(pixels)
        o, d = np.full((n, 3), np.nan), np.full((n, 3), np.nan)
        do, dd = np.full((n, 3, 2), np.nan), np.full((n, 3, 2), np.nan)
        m = self.in_area(pixels)
        if m.any():
            f, df = self._ct.evaluate(pixels[m], self._tri.find_simplex(pixels[m]))
            if self.kind == "central":
                o[m], do[m] = self.center, 0.0
                v, dv = f, df
            elif self.kind == "axial":
                a, e = self._axis
                o[m] = a + f[:, :1] * e
                do[m] = e[None, :, None] * df[:, None, 0, :]
                v, dv = f[:, 1:4], df[:, 1:4]
            else:
                o[m], do[m], v, dv = f[:, :3], df[:, :3], f[:, 3:6], df[:, 3:6]
            d[m], dd[m] = normalized_with_jacobian(v, dv)
        return o, d, do, dd

    def _direction_residual(self, px: np.ndarray, s: np.ndarray, dirs: np.ndarray):
        """Central models: (d(px) - dirs (M, 3), d d / d(u, v) (M, 3, 2)) at pixels px
        (M, 2) in area triangles s (M,), for unit directions dirs (M, 3)."""
        d, dd = normalized_with_jacobian(*self._ct.evaluate(px, s))
        return d - dirs, dd

    def _search(self, X: np.ndarray, start: np.ndarray) -> np.ndarray:
        """:func:`search_project` of points X (M, 3) from pixels start (M, 2), analytic Jacobians."""
        return search_project(lambda p: self._ray_jacobians(p)[:2], X, start,
                              tol=self.project_tol, ray_jac=self._ray_jacobians)

    @cached_property
    def _miss_bound(self) -> tuple[np.ndarray, np.ndarray]:
        """((N,) largest chord between the unit direction of each calibrated ray and
        those of its neighbours along edges of the calibrated area, (N,) the same for
        the distance between their origins)."""
        o, d = self._rays_at_nodes
        s = self._tri.simplices[self._simplex_ok]
        e = np.concatenate([s[:, [0, 1]], s[:, [1, 2]], s[:, [2, 0]]])
        chord, gap = np.zeros(len(o)), np.zeros(len(o))
        for a, b in ((0, 1), (1, 0)):
            np.maximum.at(chord, e[:, a], np.linalg.norm(d[e[:, a]] - d[e[:, b]], axis=1))
            np.maximum.at(gap, e[:, a], np.linalg.norm(o[e[:, a]] - o[e[:, b]], axis=1))
        return chord, gap

    @cached_property
    def _area_zones(self) -> np.ndarray:
        """(H, W) uint8 over the image's pixels: 2 where every pixel within 2 px is touched
        by a triangle of the calibrated area, 0 where none is, 1 between (the border)."""
        import cv2

        w, h = self.image_size
        tris = self.pixels[self._tri.simplices[self._simplex_ok]]
        touched = np.zeros((h, w), np.uint8)
        # vertices in 1/16 px; fillPoly also sets the pixels its edges pass through
        cv2.fillPoly(touched, list(np.round(tris * 16).astype(np.int32)), 1, cv2.LINE_8, shift=4)
        k = np.ones((5, 5), np.uint8)
        return cv2.dilate(touched, k) + cv2.erode(touched, k, borderValue=0)

    def in_area_fast(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """:meth:`in_area` of pixels (u, v) (N,), (N,), read off a raster of the area
        where it is clear and decided by :meth:`in_area` within 2 px of its border."""
        w, h = self.image_size
        iu, iv = np.rint(u), np.rint(v)
        with np.errstate(invalid="ignore"):
            inside = (iu >= 0) & (iu < w) & (iv >= 0) & (iv < h)
        zone = np.zeros(len(iu), np.uint8)
        zone[inside] = self._area_zones[iv[inside].astype(np.intp), iu[inside].astype(np.intp)]
        out = zone == 2
        edge = np.flatnonzero(zone == 1)
        out[edge] = self.in_area(np.column_stack([u[edge], v[edge]]))
        return out

    # --- the CameraModel interface -----------------------------------------------------
    def in_area(self, pixels: np.ndarray) -> np.ndarray:
        """(N,) bool: pixel lies in the calibrated area (where the model is defined)."""
        p = as_points(pixels, 2, "pixels")
        out = np.zeros(len(p), bool)
        fin = np.isfinite(p).all(axis=1)
        s = self._tri.find_simplex(p[fin])
        out[fin] = (s >= 0) & self._simplex_ok[np.maximum(s, 0)]
        return out

    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rays (origins (N, 3), unit directions (N, 3)) at pixels (N, 2); NaN outside the area."""
        p = as_points(pixels, 2, "pixels")
        o = np.full((len(p), 3), np.nan)
        d = np.full((len(p), 3), np.nan)
        m = self.in_area(p)
        if m.any():
            o[m], d[m] = self._rays_from_values(self._interp(p[m]))
        return o, d

    def project(self, points: np.ndarray, step_done: float = STEP_DONE,
                fallback: bool = True, table_tol: float = 0.0) -> np.ndarray:
        """Pixels (N, 2) of points (N, 3); NaN for points not imaged in the area.

        Central: looked up in the inverse table (:class:`._inverse.CentralInverse`)
        and refined by Gauss–Newton; the few that do not converge there are searched
        from their table start. Axial and non-central: searched (analytic Jacobians)
        from the calibrated ray passing closest to the point, then the second and
        third closest; a point no calibrated ray passes near is rejected at once.
        step_done (px, central models): Gauss–Newton stops after a step this short (the
        error left is ~ its square over the map's scale of variation): the default
        leaves ~1e-10 px; remap tables take 0.05 (< 1e-3 px) and fewer iterations.
        fallback (central models): search the rare points whose Gauss–Newton did not
        converge inside the area (False: leave them NaN; for remap tables).
        table_tol (px, central models): > 0: the inverse table's own value, unrefined,
        where it is known to be within table_tol of the pixel (remap tables: 1e-3).
        """
        X = as_points(points, 3, "points")
        fin = np.isfinite(X[:, 0]) & np.isfinite(X[:, 1]) & np.isfinite(X[:, 2])
        out = np.full((len(X), 2), np.nan)
        if not fin.any():
            return out
        if self.kind == "central":
            todo = slice(None) if fin.all() else np.flatnonzero(fin)   # the usual case: a view
            px, start = self._inverse.project(X[todo], step_done, table_tol)
            if fallback:
                retry = np.flatnonzero(np.isnan(px[:, 0]) & np.isfinite(start[:, 0])
                                       & np.isfinite(start[:, 1]))
                if len(retry):
                    px[retry] = self._search(X[todo][retry], start[retry])
            out[todo] = px
            return out
        todo = np.flatnonzero(fin)
        starts = self._nearest_pixels(X[todo])                       # (M, 3, 2)
        for j in range(starts.shape[1]):
            res = self._search(X[todo], starts[:, j])
            ok = np.isfinite(res).all(axis=1)
            out[todo[ok]] = res[ok]
            live = ~ok & np.isfinite(starts[:, j, 0])
            todo, starts = todo[live], starts[live]
            if len(todo) == 0:
                break
        return out

    def _nearest_pixels(self, X: np.ndarray, k: int = 12, n_best: int = 3) -> np.ndarray:
        """(M, n_best, 2) start pixels of the calibrated rays passing closest (in angle)
        to each point, best first; NaN for points that even the closest misses by more
        than 3 times what it differs by from its neighbouring rays (outside the field of
        view: the ray through a point seen lies between the calibrated rays around it)."""
        o, d = self._rays_at_nodes
        k = min(k, len(o))
        n_best = min(n_best, k)
        _, idx = self._dir_tree.query(normalize(X - self._ref_point), k=k)
        idx = idx.reshape(len(X), k)
        err = np.linalg.norm(normalize(X[:, None, :] - o[idx]) - d[idx], axis=2)
        order = np.argsort(err, axis=1)[:, :n_best]
        best = np.take_along_axis(idx, order, axis=1)
        chord, gap = (b[best[:, 0]] for b in self._miss_bound)
        # the candidates are the rays nearest in direction seen from the reference point:
        # parallax of the origins' spread about it, as seen from the point, is allowed for
        spread = float(np.linalg.norm(o - self._ref_point, axis=1).max())
        dist = np.linalg.norm(X - o[best[:, 0]], axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = 3 * (chord + (gap + spread) / dist) + 1e-9
            far = np.take_along_axis(err, order[:, :1], axis=1)[:, 0] > bound
        out = self._start_pixels[best]
        out[far] = np.nan
        return out

    @cached_property
    def _start_pixels(self) -> np.ndarray:
        """(N, 2) each calibrated pixel moved 1 % toward the centre of a triangle of the
        area containing it, so that a search starting there is not on the area's border."""
        s = self._tri.simplices
        ok = np.flatnonzero(self._simplex_ok)
        cent = self.pixels[s[ok]].mean(axis=1)
        target = self.pixels.copy()
        for j in range(3):
            target[s[ok, j]] = cent
        return self.pixels + 0.01 * (target - self.pixels)

    # --- serialisation -----------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {
            "model": self.name, "image_size": list(self.image_size), "kind": self.kind,
            "pixels": self.pixels.tolist(), "origins": self.origins.tolist(),
            "directions": self.directions.tolist(),
            "max_edge": self.max_edge, "project_tol": self.project_tol,
        }
        for name in ("center", "axis_point", "axis_dir"):
            v = getattr(self, name)
            if v is not None:
                d[name] = v.tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "GenericModel":
        if not isinstance(d, dict) or d.get("model") != cls.name:
            raise ModelError("not a generic model description")
        missing = [k for k in ("image_size", "kind", "pixels", "origins", "directions")
                   if k not in d]
        if missing:
            raise ModelError(f"generic model description lacks {', '.join(missing)}")
        if not isinstance(d["kind"], str):
            raise ModelError(f"kind must be one of {', '.join(KINDS)}")
        if not isinstance(d["image_size"], (list, tuple)):
            raise ModelError(f"image_size must be [width, height], got {d['image_size']!r:.40}")
        return cls(pixels=_floats(d["pixels"], "pixels"), origins=_floats(d["origins"], "origins"),
                   directions=_floats(d["directions"], "directions"), kind=d["kind"],
                   image_size=tuple(d["image_size"]),
                   center=_floats(d.get("center"), "center"),
                   axis_point=_floats(d.get("axis_point"), "axis_point"),
                   axis_dir=_floats(d.get("axis_dir"), "axis_dir"),
                   max_edge=_real(d.get("max_edge"), "max_edge"),
                   project_tol=_real(d.get("project_tol", 1e-7), "project_tol", optional=False))
