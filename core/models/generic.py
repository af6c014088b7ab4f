"""The generic imaging model: a ray field known at calibrated image points.

A :class:`GenericModel` holds one ray per calibrated pixel (docs/algorithms.md §1: the
pixel → ray table) and interpolates smoothly between them::

    model = GenericModel(pixels, origins, directions, image_size=(640, 480),
                         kind="central", center=c)
    o, d = model.unproject(px)        # (M, 2) -> (M, 3), (M, 3); NaN outside the area
    px = model.project(X)             # (M, 3) -> (M, 2); by search, NaN if not imaged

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
    :func:`search_project`: start at the calibrated ray nearest to the point
    (in angle seen from a reference point), then Levenberg–Marquardt on (u, v)
    minimising ``normalize(X - o(u, v)) - d(u, v)`` (the angle between the ray
    and the direction from its origin to X). A point is NaN when the best ray
    still misses it by more than ``project_tol`` radians or lies outside the area.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Callable, ClassVar

import numpy as np
from scipy.spatial import Delaunay, QhullError, cKDTree

from .base import KINDS, CameraModel, ModelError, as_points, check_image_size, normalize, register

RayFn = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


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


def barycentric_transforms(points: np.ndarray, simplices: np.ndarray) -> np.ndarray:
    """(T, 3, 2) affine maps to barycentric coordinates, laid out as scipy's
    ``Delaunay.transform``: ``[:, :2]`` inverts the matrix of columns (p0 - p2, p1 - p2),
    ``[:, 2]`` is p2; NaN for degenerate triangles."""
    p = points[simplices]                                            # (T, 3, 2)
    a, c = p[:, 0, 0] - p[:, 2, 0], p[:, 0, 1] - p[:, 2, 1]          # column p0 - p2
    b, d = p[:, 1, 0] - p[:, 2, 0], p[:, 1, 1] - p[:, 2, 1]          # column p1 - p2
    det = a * d - b * c
    scale = np.maximum(np.abs(a) + np.abs(c), 1e-300) * np.maximum(np.abs(b) + np.abs(d), 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.stack([np.stack([d, -b], axis=1), np.stack([-c, a], axis=1)], axis=1) / det[:, None, None]
    inv[np.abs(det) <= np.finfo(float).eps * scale] = np.nan
    return np.concatenate([inv, p[:, 2][:, None, :]], axis=1)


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


def _fd_jacobian(resid, pa: np.ndarray, Xa: np.ndarray, ra: np.ndarray, step: float):
    """(J (M, 3, 2), live (M,) bool) of resid(pixels, points) at pixels pa (M, 2): central
    differences, one-sided where only one side is defined; live: a side is defined."""
    J = np.empty((len(pa), 3, 2))
    live = np.ones(len(pa), bool)
    for k in range(2):
        e = np.zeros(2)
        e[k] = step
        rp, rm = resid(pa + e, Xa), resid(pa - e, Xa)
        fp, fm = np.isfinite(rp).all(axis=1), np.isfinite(rm).all(axis=1)
        J[:, :, k] = np.where((fp & fm)[:, None], (rp - rm) / (2 * step),
                              np.where(fp[:, None], (rp - ra) / step, (ra - rm) / step))
        live &= fp | fm
    return J, live


def _solve_2x2(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(M, 2) solutions of the 2×2 systems A (M, 2, 2) x = b (M, 2) by Cramer's rule."""
    det = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.column_stack([(A[:, 1, 1] * b[:, 0] - A[:, 0, 1] * b[:, 1]) / det,
                                (A[:, 0, 0] * b[:, 1] - A[:, 1, 0] * b[:, 0]) / det])


def search_project(ray_fn: RayFn, points: np.ndarray, start: np.ndarray, *,
                   tol: float = 1e-7, max_iter: int = 60, step: float = 1e-3) -> np.ndarray:
    """Pixels whose rays pass through ``points``, by Levenberg–Marquardt on (u, v).

    ray_fn: pixels (M, 2) -> (origins (M, 3), unit directions (M, 3)), NaN where undefined.
    points: (N, 3) in the model frame; start: (N, 2) initial pixels (NaN rows are skipped).
    Minimises r(u, v) = normalize(X - o) - d (3,), i.e. the angle, in radians, between
    the ray and the direction from its origin to X (0 only when X is on the ray, in front).
    step: finite-difference step in pixels (central differences, one-sided at the border
    of the defined area).
    Returns pixels (N, 2); NaN where the search did not reach |r| < tol.
    """
    X = np.asarray(points, float)
    p = np.array(start, float)
    n = len(X)
    out = np.full((n, 2), np.nan)

    def resid(px: np.ndarray, Xs: np.ndarray) -> np.ndarray:
        o, d = ray_fn(px)
        return normalize(Xs - o) - d

    act = np.flatnonzero(np.isfinite(p).all(axis=1))
    r = np.full((n, 3), np.nan)
    if len(act):
        r[act] = resid(p[act], X[act])
    act = act[np.isfinite(r[act]).all(axis=1)]
    mu = np.full(n, 1e-8)
    for it in range(max_iter):
        if len(act) == 0:
            break
        pa, Xa, ra = p[act], X[act], r[act]
        J, live = _fd_jacobian(resid, pa, Xa, ra, step)
        JtJ = np.einsum("nki,nkj->nij", J, J)
        Jtr = np.einsum("nki,nk->ni", J, ra)
        cost = np.einsum("ni,ni->n", ra, ra)
        scale = np.einsum("nii->ni", JtJ) + 1e-300
        moved = np.zeros(len(act), bool)
        converged = cost < 1e-30
        shrink = np.ones(len(act))
        for _trial in range(10):
            todo = np.flatnonzero(live & ~moved & ~converged)
            if len(todo) == 0:
                break
            A = JtJ[todo] + (mu[act[todo]][:, None] * scale[todo])[:, :, None] * np.eye(2)
            delta = _solve_2x2(A, -Jtr[todo]) * shrink[todo, None]
            cand = pa[todo] + delta
            fin = np.isfinite(cand).all(axis=1)
            rc = np.full((len(todo), 3), np.nan)
            if fin.any():
                rc[fin] = resid(cand[fin], Xa[todo[fin]])
            cc = np.einsum("ni,ni->n", rc, rc)
            defined = np.isfinite(cc)
            good = defined & (cc <= cost[todo])
            gi = todo[good]
            p[act[gi]], r[act[gi]] = cand[good], rc[good]
            mu[act[gi]] = np.maximum(mu[act[gi]] * 0.1, 1e-12)
            moved[gi] = True
            # converged: tiny step or zero residual; or stalled (at the border of the
            # defined area, or no ray through the point): after a few iterations, a
            # step that no longer decreases the cost by 1 %
            stall = 1e-12 if it < 6 else 1e-2
            converged[gi] |= ((np.abs(delta[good]).max(axis=1) < 1e-11) | (cc[good] < 1e-30)
                              | (cost[gi] - cc[good] <= stall * cost[gi]))
            # a step leaving the defined area is shortened; a step that does not
            # decrease the cost is damped
            left = todo[~defined]
            shrink[left] *= 0.3
            worse = todo[defined & ~good]
            mu[act[worse]] *= 10.0
            live[left] &= shrink[left] > 1e-6
            live[worse] &= mu[act[worse]] < 1e10
        act = act[live & moved & ~converged]
    err = np.linalg.norm(r, axis=1)
    good = np.isfinite(err) & (err < tol)
    out[good] = p[good]
    return out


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

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) of points (N, 3) by search; NaN for points not imaged in the area.

        The search starts at the calibrated ray nearest to the point (in angle); if it
        fails, again from the second and third nearest.
        """
        X = as_points(points, 3, "points")
        out = np.full((len(X), 2), np.nan)
        todo = np.flatnonzero(np.isfinite(X).all(axis=1))
        if len(todo) == 0:
            return out
        starts = self._nearest_pixels(X[todo])                       # (M, 3, 2)
        for j in range(starts.shape[1]):
            res = search_project(self.unproject, X[todo], starts[:, j], tol=self.project_tol)
            ok = np.isfinite(res).all(axis=1)
            out[todo[ok]] = res[ok]
            todo, starts = todo[~ok], starts[~ok]
            if len(todo) == 0:
                break
        return out

    def _nearest_pixels(self, X: np.ndarray, k: int = 12, n_best: int = 3) -> np.ndarray:
        """(M, n_best, 2) start pixels of the calibrated rays passing closest (in angle)
        to each point, best first."""
        o, d = self._rays_at_nodes
        k = min(k, len(o))
        n_best = min(n_best, k)
        _, idx = self._dir_tree.query(normalize(X - self._ref_point), k=k)
        idx = idx.reshape(len(X), k)
        err = np.linalg.norm(normalize(X[:, None, :] - o[idx]) - d[idx], axis=2)
        order = np.argsort(err, axis=1)[:, :n_best]
        best = np.take_along_axis(idx, order, axis=1)
        return self._start_pixels[best]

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
