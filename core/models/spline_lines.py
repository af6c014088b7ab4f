"""Smooth axial and non-central generic models: a B-spline field of lines over the image.

The non-central generic model of Schöps et al. (CVPR 2020) in origin + direction form:
each pixel's ray is a line whose direction and origin are smooth functions of the pixel.

Synopsis::

    m = SplineNoncentralModel(base=FisheyeModel(...), dcoeffs=np.zeros((9, 12, 3)),
                              ocoeffs=np.zeros((9, 12, 3)), image_size=(1280, 960))
    origins, directions = m.unproject(pixels)      # (N, 2) -> (N, 3), (N, 3), closed form
    pixels = m.project(points)                     # (N, 3) -> (N, 2), Newton

Model (model frame: the base camera's frame, z forward, x right, y down; lengths in
target units). The control points cover the image rectangle ``[-0.5, w − 0.5] ×
[-0.5, h − 0.5]`` uniformly (nx − 3 intervals across, ny − 3 down); W(p) are the 16
cubic B-spline weights of pixel p. The ray of p is ``o(p) + λ d(p)``, λ > 0, with

* ``d(p) = normalize(b(p) + Σ W D)``: b the unit direction of the central ``base`` model
  (the parametric fit the calibration started from), D (ny, nx, 3) unit-free corrections;
* non-central (``SplineNoncentralModel``): ``o(p) = Σ W O``, O (ny, nx, 3) target units;
* axial (``SplineAxialModel``): ``o(p) = (Σ W s) a``, s (ny, nx, 1) target units along
  the unit ``axis`` a through the frame's origin.

Regions (``regions``, e.g. the tiles of a stereo pair recorded side by side): rectangles
(u0, v0, u1, v1) px, pixel-edge coordinates, that do not overlap; each carries its own
grid of nx × ny control points over its rectangle (dcoeffs (R, ny, nx, 3), ocoeffs
(R, ny, nx, c)), so the line field may jump between regions; a pixel in none has no
ray. Without regions (the default) one grid covers the image (dcoeffs (ny, nx, 3)).

Zero corrections are the base itself. ``unproject`` is NaN outside the image and where
the base is. ``project`` solves ``X ∈ line(p)`` for p by Newton's method on the 2D
tangent-plane residual of X − o(p) about d(p), with analytic derivatives of the spline
fields (the base's by central differences), kept inside the start's region (a point whose
solution lies outside stops at its border and is NaN), from the sample ray
of a 41 × 31 pixel grid nearest in angle (or from ``near``); NaN where it does not
converge, the ray found misses the point by more than ``ANGLE_TOL`` or the point lies
behind it. A point that several regions image (both cameras of a stereo pair) has an
image in each: ``project`` returns the one of the nearest sample ray, or, with ``near``,
the one nearest ``near`` (:meth:`project_observed`: nearest the observed pixel).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import ClassVar

import numpy as np

from .base import (CameraModel, ModelError, as_points, check_finite, check_image_size,
                   model_from_dict, normalize, register)
from .spline import MIN_KNOTS, bspline_basis

NEWTON_ITERATIONS = 30
NEWTON_TOL_PX = 1e-7
ANGLE_TOL = 1e-6            # rad: a converged pixel whose ray still misses the point by more is NaN
START_GRID = (41, 31)
BASE_STEP_PX = 1e-3         # central-difference step of the base's directions
CHUNK = 4096


def check_regions(regions, image_size, name: str) -> tuple:
    """``regions`` as a tuple of float 4-tuples (u0, v0, u1, v1), each inside the image
    [−0.5, w − 0.5] × [−0.5, h − 0.5] with u0 < u1, v0 < v1, no two overlapping; ()
    for none. Raises ModelError."""
    try:
        rects = np.asarray(regions, float).reshape(-1, 4) if len(regions) else np.zeros((0, 4))
    except (TypeError, ValueError):
        raise ModelError(f"{name} regions must be rectangles (u0, v0, u1, v1), got {regions!r}") from None
    w, h = image_size
    lo, hi = np.array([-0.5, -0.5]), np.array([w - 0.5, h - 0.5])
    for i, (u0, v0, u1, v1) in enumerate(rects):
        if not (np.isfinite([u0, v0, u1, v1]).all() and u0 < u1 and v0 < v1
                and np.all([u0, v0] >= lo - 1e-9) and np.all([u1, v1] <= hi + 1e-9)):
            raise ModelError(f"{name} region {i} must be a rectangle u0 < u1, v0 < v1 inside "
                             f"the image, got {tuple(float(x) for x in rects[i])}")
        for j in range(i):
            a = rects[j]
            if u0 < a[2] and a[0] < u1 and v0 < a[3] and a[1] < v1:
                raise ModelError(f"{name} regions {j} and {i} overlap")
    return tuple(tuple(float(x) for x in r) for r in rects)



def tangent_frames(g: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rows t1, t2, n: an orthonormal frame with n = g / |g| (g (N, 3))."""
    n = normalize(g)
    helper = np.where((np.abs(n[:, 0]) < 0.9)[:, None], [1.0, 0, 0], [0, 1.0, 0])
    t1 = normalize(np.cross(helper, n))
    return np.stack([t1, np.cross(n, t1), n], axis=1)


class SplineLinesModel(CameraModel):
    """Common part of :class:`SplineAxialModel` and :class:`SplineNoncentralModel`
    (module docstring): base, dcoeffs ((R,) ny, nx, 3), ocoeffs ((R,) ny, nx, 3 or 1),
    image_size, regions (R rectangles or none). Subclasses add ``with_coeffs(dcoeffs,
    ocoeffs, axis=None)``: a copy with new control points (and, axial, axis)."""

    base: CameraModel
    dcoeffs: np.ndarray
    ocoeffs: np.ndarray
    image_size: tuple
    regions: tuple = ()
    n_origin: ClassVar[int] = 3

    def _check(self):
        if not isinstance(self.base, CameraModel) or self.base.kind != "central":
            raise ModelError(f"{self.name} base must be a central camera model, got "
                             f"{type(self.base).__name__}")
        check_finite(dcoeffs=self.dcoeffs, ocoeffs=self.ocoeffs)
        object.__setattr__(self, "image_size", check_image_size(self.image_size))
        regions = check_regions(self.regions, self.image_size, self.name)
        object.__setattr__(self, "regions", regions)
        d, o = np.array(self.dcoeffs, float), np.array(self.ocoeffs, float)
        lead = (len(regions),) if regions else ()
        if (d.ndim != 3 + len(lead) or d.shape[:len(lead)] != lead or d.shape[-1] != 3
                or min(d.shape[-3:-1]) < MIN_KNOTS):
            want = "(R, ny, nx, 3) for R regions" if regions else "(ny, nx, 3)"
            raise ModelError(f"{self.name} dcoeffs must have shape {want} with nx, ny ≥ "
                             f"{MIN_KNOTS}, got {np.shape(self.dcoeffs)}")
        if o.shape != d.shape[:-1] + (self.n_origin,):
            raise ModelError(f"{self.name} ocoeffs must have shape {d.shape[:-1] + (self.n_origin,)}, "
                             f"got {np.shape(self.ocoeffs)}")
        for a in (d, o):
            a.setflags(write=False)
        object.__setattr__(self, "dcoeffs", d)
        object.__setattr__(self, "ocoeffs", o)

    # --- the spline grid ------------------------------------------------------------
    @property
    def knots(self) -> tuple[int, int]:
        """(nx, ny): control points across x and y (of each region)."""
        return self.dcoeffs.shape[-2], self.dcoeffs.shape[-3]

    @property
    def rects(self) -> np.ndarray:
        """(R, 4) the regions' rectangles (u0, v0, u1, v1) px; without regions the image."""
        if self.regions:
            return np.array(self.regions, float)
        w, h = self.image_size
        return np.array([[-0.5, -0.5, w - 0.5, h - 0.5]])

    def region_of(self, p: np.ndarray) -> np.ndarray:
        """(N,) index of the region holding each pixel p (N, 2) (the first, on a shared
        border), −1 for none."""
        out = np.full(len(p), -1)
        with np.errstate(invalid="ignore"):
            for r, (u0, v0, u1, v1) in reversed(list(enumerate(self.rects))):
                out[(p[:, 0] >= u0) & (p[:, 0] <= u1) & (p[:, 1] >= v0) & (p[:, 1] <= v1)] = r
        return out

    def patch(self, p: np.ndarray, reg: np.ndarray | None = None):
        """(index (N, 16) into the flattened ((R·)ny·nx) grid, weights (N, 16), d weights /
        dp (N, 16, 2) per px, inside (N,)) of pixels p (N, 2), in the regions ``reg``
        (N,) (default :meth:`region_of`; a pixel outside its given region is not inside)."""
        nx, ny = self.knots
        if reg is None:
            reg = self.region_of(p)
        else:
            box = self.rects[np.maximum(reg, 0)]
            with np.errstate(invalid="ignore"):
                reg = np.where((p >= box[:, :2]).all(axis=1) & (p <= box[:, 2:]).all(axis=1),
                               reg, -1)
        inside = reg >= 0
        u0, v0, u1, v1 = self.rects[np.maximum(reg, 0)].T
        hx, hy = (u1 - u0) / (nx - 3), (v1 - v0) / (ny - 3)
        sx = np.where(inside, (p[:, 0] - u0) / hx, 0.0)
        sy = np.where(inside, (p[:, 1] - v0) / hy, 0.0)
        kx, wx, dwx = bspline_basis(np.clip(sx, 0, nx - 3), nx)
        ky, wy, dwy = bspline_basis(np.clip(sy, 0, ny - 3), ny)
        ar = np.arange(4)
        index = (ky[:, None] + ar)[:, :, None] * nx + (kx[:, None] + ar)[:, None, :]
        index = index + (np.maximum(reg, 0) * nx * ny)[:, None, None]
        wt = wy[:, :, None] * wx[:, None, :]
        dw = np.stack([wy[:, :, None] * dwx[:, None, :] / hx[:, None, None],
                       dwy[:, :, None] * wx[:, None, :] / hy[:, None, None]], axis=-1)
        n = len(p)
        return index.reshape(n, 16), wt.reshape(n, 16), dw.reshape(n, 16, 2), inside

    def base_directions(self, p: np.ndarray, jacobian: bool = False):
        """Unit base directions b (N, 3) of pixels p (N, 2); with ``jacobian`` also
        db/dp (N, 3, 2) by differences over 2 × ``BASE_STEP_PX`` (central, shifted inside
        the image at its border)."""
        b = self.base.unproject(p)[1]
        if not jacobian:
            return b
        h = BASE_STEP_PX
        lo = np.clip(p - h, -0.5, np.array(self.image_size) - 0.5 - 2 * h)   # inside the image
        J = np.stack([(self.base.unproject(lo + 2 * h * e + (1 - e) * (p - lo))[1]
                       - self.base.unproject(lo + (1 - e) * (p - lo))[1]) / (2 * h)
                      for e in np.eye(2)], axis=-1)
        return b, J

    def origin_values(self, index, w, dw=None):
        """Origins (N, 3) of the patches (and d origin / dp (N, 3, 2) with ``dw``)."""
        O = self.ocoeffs.reshape(-1, self.n_origin)[index]                 # (N, 16, c)
        o = np.einsum("nk,nkc->nc", w, O)
        J = None if dw is None else np.einsum("nkc,nkd->ncd", O, dw)
        if self.n_origin == 1:
            a = np.asarray(self.axis)
            o = o * a
            J = None if J is None else a[None, :, None] * J
        return o, J

    def fields(self, p: np.ndarray, jacobian: bool = False, reg: np.ndarray | None = None):
        """(g (N, 3) unnormalised directions, o (N, 3) origins, inside (N,)) of pixels p
        (in regions ``reg``, :meth:`patch`); with ``jacobian`` also dg/dp, do/dp (N, 3, 2)."""
        index, w, dw, inside = self.patch(p, reg)
        D = self.dcoeffs.reshape(-1, 3)[index]
        if jacobian:
            b, Jb = self.base_directions(p, jacobian=True)
            o, Jo = self.origin_values(index, w, dw)
            return (b + np.einsum("nk,nkc->nc", w, D), o, inside,
                    Jb + np.einsum("nkc,nkd->ncd", D, dw), Jo)
        return (self.base_directions(p) + np.einsum("nk,nkc->nc", w, D),
                self.origin_values(index, w)[0], inside)

    # --- geometry -----------------------------------------------------------------
    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = as_points(pixels, 2, "pixels")
        g, o, inside = self.fields(np.where(np.isfinite(p), p, 0.0))
        bad = ~(self.in_image(p) & inside) | ~np.isfinite(g).all(axis=1)
        d = normalize(g)
        o[bad], d[bad] = np.nan, np.nan
        return o, d

    @cached_property
    def _samples(self):
        """(pixels (G, 2), origins, directions (G, 3)) of the start grid (over each
        region), where it has rays."""
        px = []
        for u0, v0, u1, v1 in self.rects:
            gu, gv = np.meshgrid(np.linspace(max(u0, 0), min(u1, self.image_size[0] - 1), START_GRID[0]),
                                 np.linspace(max(v0, 0), min(v1, self.image_size[1] - 1), START_GRID[1]))
            px.append(np.column_stack([gu.ravel(), gv.ravel()]))
        px = np.concatenate(px)
        o, d = self.unproject(px)
        ok = np.isfinite(d).all(axis=1)
        return px[ok], o[ok], d[ok]

    def _start(self, X: np.ndarray) -> np.ndarray:
        """(N, 2) start pixels: the grid sample whose ray passes X at the smallest angle."""
        px, o, d = self._samples
        if not len(px):
            return np.full((len(X), 2), np.nan)
        ud = X @ d.T - (o * d).sum(axis=1)                                 # (N, G): (X − o)·d
        uu = (X * X).sum(axis=1)[:, None] - 2 * X @ o.T + (o * o).sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = ud / np.sqrt(np.maximum(uu, 1e-300))
        return px[np.argmax(np.nan_to_num(cos, nan=-2.0), axis=1)]

    def _newton(self, X: np.ndarray, p: np.ndarray, reg: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) whose line passes through X (N, 3), from p (N, 2), kept in the
        regions ``reg`` (N,) (module docstring)."""
        box = self.rects[np.maximum(reg, 0)]
        lo_all, hi_all = box[:, :2], box[:, 2:]
        p = np.clip(p, lo_all, hi_all)
        p[reg < 0] = np.nan
        done = ~np.isfinite(p).all(axis=1)
        for _ in range(NEWTON_ITERATIONS):
            act = np.flatnonzero(~done)
            if not len(act):
                break
            g, o, inside, Jg, Jo = self.fields(p[act], jacobian=True, reg=reg[act])
            F = tangent_frames(g)
            e = X[act] - o
            ez = np.einsum("nc,nc->n", F[:, 2], e)
            rho = np.einsum("nkc,nc->nk", F[:, :2], e) / ez[:, None]
            Te = -np.einsum("nkc,ncd->nkd", F[:, :2], Jo) + rho[:, :, None] * np.einsum(
                "nc,ncd->nd", F[:, 2], Jo)[:, None, :]
            J = Te / ez[:, None, None] - np.einsum("nkc,ncd->nkd", F[:, :2], Jg) / np.linalg.norm(
                g, axis=1)[:, None, None]
            with np.errstate(invalid="ignore", divide="ignore"):
                step = np.linalg.solve(J, rho[:, :, None])[:, :, 0] if len(act) else rho
            lost = ~np.isfinite(step).all(axis=1) | ~(ez > 0) | ~inside
            conv = ~lost & (np.abs(step).max(axis=1) < NEWTON_TOL_PX)
            new = np.clip(p[act] - np.nan_to_num(step), lo_all[act], hi_all[act])
            lost |= ~conv & (np.abs(new - p[act]).max(axis=1) < NEWTON_TOL_PX)   # held at the border
            p[act] = np.where(lost[:, None], np.nan, new)
            done[act[conv | lost]] = True
        p[~done] = np.nan
        return p

    def _project(self, X: np.ndarray, start: np.ndarray, reg: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) of finite points X (N, 3) found in regions ``reg`` from ``start``."""
        q = self._newton(X, start, reg)
        g, o, inside = self.fields(np.where(np.isfinite(q), q, 0.0), reg=reg)
        d = normalize(g)
        u = X - o
        miss = np.linalg.norm(np.cross(normalize(u), d), axis=1)
        q[~(miss <= ANGLE_TOL) | ~((u * d).sum(axis=1) > 0) | ~inside] = np.nan
        return q

    def project_observed(self, points: np.ndarray, pixels: np.ndarray) -> np.ndarray:
        return self.project(points, near=pixels) if self.regions else self.project(points)

    def project(self, points: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
        """Pixels (N, 2) of points (N, 3), NaN where not imaged; near (N, 2): the image of
        X nearest to it (for a camera that images a point twice; with regions, the
        nearest of the images found in each region from its pixel nearest ``near``)."""
        X = as_points(points, 3, "points")
        if near is not None:
            near = as_points(near, 2, "near")
        out = np.full((len(X), 2), np.nan)
        rects = self.rects
        for a in range(0, len(X), CHUNK):
            Xa = X[a:a + CHUNK]
            ok = np.isfinite(Xa).all(axis=1)
            if not ok.any():
                continue
            if near is None:
                start = self._start(Xa[ok])
                out[a:a + CHUNK][ok] = self._project(Xa[ok], start, self.region_of(start))
                continue
            na = near[a:a + CHUNK][ok]
            best, dist = np.full((len(na), 2), np.nan), np.full(len(na), np.inf)
            for r, box in enumerate(rects):
                q = self._project(Xa[ok], np.clip(na, box[:2], box[2:]), np.full(len(na), r))
                e = np.linalg.norm(q - na, axis=1)
                better = np.isfinite(e) & (e < dist)
                best[better], dist[better] = q[better], e[better]
            out[a:a + CHUNK][ok] = best
        return out

    # --- parameters ----------------------------------------------------------------
    def _dict(self) -> dict:
        """The description; ``regions`` only when there are some (a file without them,
        as every file before regions existed, is one grid over the image; a file with
        them has (R, ny, nx, 3) coefficients, which a reader without regions refuses)."""
        out = {"model": self.name, "image_size": list(self.image_size),
               "base": self.base.to_dict(), "dcoeffs": self.dcoeffs.tolist(),
               "ocoeffs": self.ocoeffs.tolist()}
        if self.regions:
            out["regions"] = [list(r) for r in self.regions]
        return out


def _read(cls, d: dict, **extra):
    try:
        kw = {k: f(d[k]) for k, f in extra.items()}
        regions = tuple(tuple(float(x) for x in r) for r in d.get("regions", ()))
        return cls(model_from_dict(d["base"]), np.asarray(d["dcoeffs"], float),
                   np.asarray(d["ocoeffs"], float), tuple(d["image_size"]), regions=regions,
                   **kw)
    except ModelError:
        raise
    except (KeyError, TypeError, ValueError) as e:
        raise ModelError(f"bad {cls.name} model description: {type(e).__name__} {e}") from None


@register
@dataclass(frozen=True, eq=False)
class SplineNoncentralModel(SplineLinesModel):
    """Non-central smooth line field: origins ``Σ W O`` (module docstring)."""

    base: CameraModel
    dcoeffs: np.ndarray
    ocoeffs: np.ndarray
    image_size: tuple
    regions: tuple = ()

    name: ClassVar[str] = "spline-noncentral"
    kind: ClassVar[str] = "noncentral"

    def __post_init__(self):
        self._check()

    def with_coeffs(self, dcoeffs, ocoeffs, axis=None) -> "SplineNoncentralModel":
        return SplineNoncentralModel(self.base, np.reshape(dcoeffs, self.dcoeffs.shape),
                                     np.reshape(ocoeffs, self.ocoeffs.shape), self.image_size,
                                     self.regions)

    def to_dict(self) -> dict:
        return self._dict()

    @classmethod
    def from_dict(cls, d: dict) -> "SplineNoncentralModel":
        return _read(cls, d)


@register
@dataclass(frozen=True, eq=False)
class SplineAxialModel(SplineLinesModel):
    """Axial smooth line field: origins ``(Σ W s) a`` on the unit ``axis`` a (3,)
    through the model frame's origin (module docstring)."""

    base: CameraModel
    dcoeffs: np.ndarray
    ocoeffs: np.ndarray
    image_size: tuple
    axis: tuple = (1.0, 0.0, 0.0)
    regions: tuple = ()

    name: ClassVar[str] = "spline-axial"
    kind: ClassVar[str] = "axial"
    n_origin: ClassVar[int] = 1

    def __post_init__(self):
        check_finite(axis=self.axis)
        a = np.asarray(self.axis, float).ravel()
        if a.shape != (3,) or np.linalg.norm(a) < 1e-12:
            raise ModelError(f"spline-axial axis must be a non-zero 3-vector, got {self.axis!r}")
        n = np.linalg.norm(a)
        if abs(n - 1.0) > 1e-12:       # a unit axis is kept as given: exact round trips
            a = a / n
        object.__setattr__(self, "axis", tuple(float(x) for x in a))
        self._check()

    def with_coeffs(self, dcoeffs, ocoeffs, axis=None) -> "SplineAxialModel":
        return SplineAxialModel(self.base, np.reshape(dcoeffs, self.dcoeffs.shape),
                                np.reshape(ocoeffs, self.ocoeffs.shape), self.image_size,
                                self.axis if axis is None else tuple(axis), self.regions)

    def to_dict(self) -> dict:
        return {**self._dict(), "axis": list(self.axis)}

    @classmethod
    def from_dict(cls, d: dict) -> "SplineAxialModel":
        return _read(cls, d, axis=lambda a: tuple(float(x) for x in a))
