"""Smooth central generic model: a parametric base plus a cubic B-spline correction.

The splined model of mrcal and the central generic model of Schöps et al. (CVPR 2020):
a smooth field of ray directions over the image, with analytic derivatives.

Synopsis::

    m = SplineModel(base=FisheyeModel(...), xi=1.5, domain=(-1, 1, -0.8, 0.8),
                    coeffs=np.zeros((12, 16, 2)), image_size=(1280, 960),
                    radial=np.zeros(16), radial_range=(0.2, 1.1))    # radial: optional
    pixels = m.project(points)                      # (N, 3) -> (N, 2), closed form
    origins, directions = m.unproject(pixels)       # (N, 2) -> (N, 3), (N, 3), Newton

Model (camera frame: centre at the origin, z forward, x right, y down). A direction
``P = (x, y, z)`` at angle θ from the optical axis has spline coordinates
``q = (x, y) / (z + ξ |P|)`` (the unified sphere's: ξ = 0 pinhole, ξ = 1
stereographic, ξ > 1 closer to an equidistant fisheye; one-to-one for cos θ > −ξ,
or > −1/ξ when ξ > 1; ξ is chosen so that q grows like the pixel radius). Its pixel is

    (u, v) = base.project(P) + Δ(q) + (q / ρ₁) g(|q|)

where ``base`` is a central parametric model (the fit the calibration started from),
Δ (px) a uniform tensor-product cubic B-spline with control points ``coeffs``
(ny, nx, 2) over the rectangle ``domain = (x0, x1, y0, y1)`` of q (nx − 3 intervals
across x, ny − 3 across y), and g (px) an optional radial profile: a uniform cubic
B-spline in ρ = |q| with control points ``radial`` (nr,) over ``radial_range`` =
(ρ₀, ρ₁), held at its end values outside it (a rotationally symmetric displacement
along q: the profile of a mirror or lens about the base's axis, which the 2-D grid
could only follow with fine knots in both directions). Zero control points are the
base itself. ``project``
returns NaN outside the domain and where the base does; ``unproject`` returns NaN
outside the image and solves the 2×2 system in q by Newton's method, from the base's
ray, with the Jacobian of the spline analytic and the base's by central differences,
to 1e-9 px.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.ndimage import map_coordinates

from .base import (CameraModel, ModelError, as_points, check_finite, check_image_size,
                   model_from_dict, register)

NEWTON_TOL_PX = 1e-9
NEWTON_ITERATIONS = 30
MIN_KNOTS = 4


def bspline_basis(s: np.ndarray, n: int):
    """Uniform cubic B-spline basis at knot coordinates s (N,) in [0, n − 3].

    Returns (k (N,) int: first of the 4 control points, w (N, 4) weights, dw (N, 4)
    their derivatives with respect to s).
    """
    k = np.clip(np.floor(s), 0, n - 4).astype(np.intp)
    t = s - k
    t2, u = t * t, 1.0 - t
    w = np.stack([u * u * u, 3 * t2 * t - 6 * t2 + 4, -3 * t2 * t + 3 * t2 + 3 * t + 1,
                  t2 * t], axis=-1) / 6.0
    dw = np.stack([-u * u, 3 * t2 - 4 * t, -3 * t2 + 2 * t + 1, t2], axis=-1) / 2.0
    return k, w, dw


def base_coordinates(P: np.ndarray, xi: float, jacobian: bool = False):
    """Unified-sphere coordinates q = (x, y) / (z + ξ |P|) (N, 2) of directions P (N, 3)
    (any length); NaN where the mapping is not one-to-one (cos θ ≤ −ξ, or ≤ −1/ξ when
    ξ > 1); with ``jacobian`` also dq/dP (N, 2, 3)."""
    n = np.sqrt(np.einsum("ij,ij->i", P, P))
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = P[:, 2] / n
        limit = -xi if xi <= 1 else -1.0 / xi
        den = np.where(cos > limit + 1e-12, P[:, 2] + xi * n, np.nan)
        q = P[:, :2] / den[:, None]
        if not jacobian:
            return q
        dden = xi * P / n[:, None]                      # d(z + ξ|P|)/dP
        dden[:, 2] += 1.0
        J = -q[:, :, None] * dden[:, None, :] / den[:, None, None]
    J[:, 0, 0] += 1.0 / den
    J[:, 1, 1] += 1.0 / den
    return q, J


def from_base(q: np.ndarray, xi: float) -> np.ndarray:
    """Unit directions (N, 3) of unified-sphere coordinates q (N, 2); NaN beyond the
    largest radius (ξ > 1)."""
    r2 = (q * q).sum(axis=1)
    with np.errstate(invalid="ignore"):
        eta = (xi + np.sqrt(1.0 + (1.0 - xi * xi) * r2)) / (1.0 + r2)
    return np.column_stack([eta[:, None] * q, eta - xi])


@register
@dataclass(frozen=True, eq=False)
class SplineModel(CameraModel):
    """Central model: parametric ``base`` + B-spline correction (px) in coordinates q(ξ).

    base: a central CameraModel; xi ≥ 0: the spline coordinates' ξ; domain:
    (x0, x1, y0, y1), the rectangle of q the spline covers (x0 < x1, y0 < y1); coeffs:
    (ny, nx, 2) control points in px, nx, ny ≥ 4; image_size: (width, height) px;
    radial: (nr,) control points of the radial profile in px, nr = 0 (none) or ≥ 4;
    radial_range: (ρ₀, ρ₁), 0 ≤ ρ₀ < ρ₁, the radii of q it spans.
    """

    base: CameraModel
    xi: float
    domain: tuple
    coeffs: np.ndarray
    image_size: tuple
    radial: np.ndarray | None = None
    radial_range: tuple = (0.0, 1.0)

    name: ClassVar[str] = "spline-central"
    kind: ClassVar[str] = "central"

    def __post_init__(self):
        if not isinstance(self.base, CameraModel) or self.base.kind != "central":
            raise ModelError(f"spline base must be a central camera model, got {type(self.base).__name__}")
        check_finite(xi=self.xi, domain=self.domain, coeffs=self.coeffs)
        object.__setattr__(self, "image_size", check_image_size(self.image_size))
        if self.xi < 0:
            raise ModelError(f"spline xi must be ≥ 0, got {self.xi}")
        dom = tuple(float(x) for x in np.asarray(self.domain, float).ravel())
        if len(dom) != 4 or not (dom[0] < dom[1] and dom[2] < dom[3]):
            raise ModelError(f"spline domain must be (x0, x1, y0, y1) with x0 < x1, y0 < y1, got {self.domain!r}")
        c = np.array(self.coeffs, float)
        if c.ndim != 3 or c.shape[2] != 2 or min(c.shape[:2]) < MIN_KNOTS:
            raise ModelError(f"spline coeffs must have shape (ny, nx, 2) with nx, ny ≥ "
                             f"{MIN_KNOTS}, got {np.shape(self.coeffs)}")
        c.setflags(write=False)
        r = np.zeros(0) if self.radial is None else np.array(self.radial, float).ravel()
        rr = tuple(float(x) for x in np.asarray(self.radial_range, float).ravel())
        check_finite(radial=r, radial_range=rr)
        if r.size and r.size < MIN_KNOTS:
            raise ModelError(f"spline radial profile needs 0 or ≥ {MIN_KNOTS} control points, got {r.size}")
        if len(rr) != 2 or not 0 <= rr[0] < rr[1]:
            raise ModelError(f"spline radial_range must be (ρ0, ρ1) with 0 ≤ ρ0 < ρ1, got {self.radial_range!r}")
        r.setflags(write=False)
        object.__setattr__(self, "domain", dom)
        object.__setattr__(self, "coeffs", c)
        object.__setattr__(self, "radial", r)
        object.__setattr__(self, "radial_range", rr)

    # --- the spline -----------------------------------------------------------------
    @property
    def knots(self) -> tuple[int, int]:
        """(nx, ny): control points across x and y."""
        return self.coeffs.shape[1], self.coeffs.shape[0]

    @property
    def spacing(self) -> tuple[float, float]:
        """(hx, hy): knot spacing in base coordinates."""
        nx, ny = self.knots
        x0, x1, y0, y1 = self.domain
        return (x1 - x0) / (nx - 3), (y1 - y0) / (ny - 3)

    def knot_coordinates(self, q: np.ndarray):
        """(sx, sy, inside): q (N, 2) in knot units, and whether it lies in the domain."""
        nx, ny = self.knots
        hx, hy = self.spacing
        sx = (q[:, 0] - self.domain[0]) / hx
        sy = (q[:, 1] - self.domain[2]) / hy
        with np.errstate(invalid="ignore"):
            inside = (sx >= 0) & (sx <= nx - 3) & (sy >= 0) & (sy <= ny - 3)
        return np.where(inside, sx, 0.0), np.where(inside, sy, 0.0), inside

    def patch(self, q: np.ndarray):
        """Control points and weights of q (N, 2): (index (N, 16) into the flattened
        (ny·nx) grid, weights (N, 16), d weights / dq (N, 16, 2), inside (N,))."""
        nx, ny = self.knots
        hx, hy = self.spacing
        sx, sy, inside = self.knot_coordinates(q)
        kx, wx, dwx = bspline_basis(sx, nx)
        ky, wy, dwy = bspline_basis(sy, ny)
        ar = np.arange(4)
        index = ((ky[:, None] + ar)[:, :, None] * nx + (kx[:, None] + ar)[:, None, :])
        w = wy[:, :, None] * wx[:, None, :]
        dw = np.stack([wy[:, :, None] * dwx[:, None, :] / hx,
                       dwy[:, :, None] * wx[:, None, :] / hy], axis=-1)
        n = len(q)
        return index.reshape(n, 16), w.reshape(n, 16), dw.reshape(n, 16, 2), inside

    def correction(self, q: np.ndarray, jacobian: bool = False):
        """Δ(q) (N, 2) px, NaN outside the domain; with ``jacobian`` also dΔ/dq
        (N, 2, 2) and the patch (index, weights). Values alone are evaluated by
        ``scipy.ndimage.map_coordinates`` (its cubic B-spline at knot coordinate s + 1 is
        this basis at s)."""
        if not jacobian:
            sx, sy, inside = self.knot_coordinates(q)
            at = np.stack([sy + 1.0, sx + 1.0])
            out = np.column_stack([map_coordinates(self.coeffs[:, :, c], at, order=3,
                                                   prefilter=False, mode="nearest")
                                   for c in range(2)])
            out[~inside] = np.nan
            return out + self.radial_correction(q) if self.radial.size else out
        index, w, dw, inside = self.patch(q)
        C = self.coeffs.reshape(-1, 2)[index]                        # (N, 16, 2)
        out = np.einsum("nk,nkc->nc", w, C)
        out[~inside] = np.nan
        J = np.einsum("nkc,nkd->ncd", C, dw)
        if self.radial.size:
            dr, Jr, _, _ = self.radial_correction(q, jacobian=True)
            out, J = out + dr, J + Jr
        return out, J, index, w

    def radial_correction(self, q: np.ndarray, jacobian: bool = False):
        """(q / ρ₁) g(|q|) (N, 2) px of q (N, 2) (zero without a profile); with
        ``jacobian`` also its d / dq (N, 2, 2), the profile's control points it uses
        (N, 4) and d correction / d radial[those] (N, 2, 4)."""
        n, (r0, r1) = self.radial.size, self.radial_range
        if not n:
            z = np.zeros_like(q)
            return (z, np.zeros((len(q), 2, 2)), np.zeros((len(q), 4), np.intp),
                    np.zeros((len(q), 2, 4))) if jacobian else z
        rho = np.hypot(q[:, 0], q[:, 1])
        s = (rho - r0) * ((n - 3) / (r1 - r0))
        inside = (s > 0) & (s < n - 3)                     # held at the end values outside
        s = np.clip(np.nan_to_num(s), 0.0, n - 3)
        if not jacobian:                                   # as in correction()
            g = map_coordinates(self.radial, (s + 1.0)[None], order=3, prefilter=False,
                                mode="nearest")
            return q * (g / r1)[:, None]
        k, w, dw = bspline_basis(s, n)
        index = k[:, None] + np.arange(4)
        h = self.radial[index]
        g = np.einsum("nk,nk->n", w, h)
        out = q * (g / r1)[:, None]
        dg = np.where(inside, np.einsum("nk,nk->n", dw, h) * ((n - 3) / (r1 - r0)), 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(rho[:, None] > 0, q / rho[:, None], 0.0)
        J = (g[:, None, None] * np.eye(2) + q[:, :, None] * (dg[:, None] * u)[:, None, :]) / r1
        return out, J, index, q[:, :, None] * w[:, None, :] / r1

    def _base_jacobian(self, P: np.ndarray) -> np.ndarray:
        """d base.project / dP (N, 2, 3) by central differences (the base is fixed)."""
        h = 1e-6 * np.maximum(np.linalg.norm(P, axis=1), 1e-12)[:, None]
        cols = []
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            cols.append((self.base.project(P + h * e) - self.base.project(P - h * e)) / (2 * h))
        return np.stack(cols, axis=-1)

    # --- geometry -----------------------------------------------------------------
    def project(self, points: np.ndarray) -> np.ndarray:
        P = as_points(points, 3, "points")
        out = np.empty((len(P), 2))
        for a in range(0, len(P), 1 << 17):       # bounded temporaries; NaN rows stay NaN
            Pa = P[a:a + (1 << 17)]
            out[a:a + len(Pa)] = self.base.project(Pa) + self.correction(base_coordinates(Pa, self.xi))
        return out

    def project_jacobian(self, points: np.ndarray):
        """For bundle adjustment: (pixels (N, 2), d pixel / d point (N, 2, 3), patch
        index (N, 16) and weights (N, 16): d pixel / d coeffs[index] = weight · I₂).
        Rows the model cannot image are NaN with zero derivatives."""
        P = as_points(points, 3, "points")
        q, Jq = base_coordinates(P, self.xi, jacobian=True)
        ok = np.isfinite(q).all(axis=1)
        q = np.where(ok[:, None], q, self.domain[0] - 1.0)       # outside: NaN below
        dpx, Jd, index, w = self.correction(q, jacobian=True)
        px = self.base.project(P) + dpx
        J = self._base_jacobian(P) + np.einsum("ncd,nde->nce", Jd, np.nan_to_num(Jq))
        bad = ~np.isfinite(px).all(axis=1) | ~np.isfinite(J).all(axis=(1, 2))
        px[bad], J[bad], w[bad] = np.nan, 0.0, 0.0
        return px, J, index, w

    def _pixels_of_q(self, q: np.ndarray):
        """(pixels (N, 2), d pixel / dq (N, 2, 2)) of spline coordinates q (N, 2)."""
        P = from_base(q, self.xi)
        dpx, Jd, _, _ = self.correction(q, jacobian=True)
        h = 1e-7
        Jb = np.stack([(self.base.project(from_base(q + h * e, self.xi))
                        - self.base.project(from_base(q - h * e, self.xi))) / (2 * h)
                       for e in np.eye(2)], axis=-1)
        return self.base.project(P) + dpx, Jb + Jd

    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = as_points(pixels, 2, "pixels")
        q = base_coordinates(self.base.unproject(p)[1], self.xi)
        done = ~self.in_image(p) | ~np.isfinite(q).all(axis=1)
        q[done] = np.nan
        for _ in range(NEWTON_ITERATIONS):
            act = np.flatnonzero(~done)
            if not len(act):
                break
            px, J = self._pixels_of_q(q[act])
            g = px - p[act]
            conv = np.abs(g).max(axis=1) < NEWTON_TOL_PX
            det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
            with np.errstate(invalid="ignore", divide="ignore"):
                step = np.column_stack([J[:, 1, 1] * g[:, 0] - J[:, 0, 1] * g[:, 1],
                                        J[:, 0, 0] * g[:, 1] - J[:, 1, 0] * g[:, 0]]) / det[:, None]
            lost = ~np.isfinite(step).all(axis=1) & ~conv
            q[act[~conv]] -= step[~conv]
            q[act[lost]] = np.nan
            done[act[conv | lost]] = True
        q[~done] = np.nan                         # no convergence
        d = from_base(q, self.xi)
        return np.where(np.isfinite(d), 0.0, np.nan), d

    # --- parameters ----------------------------------------------------------------
    def with_coeffs(self, coeffs: np.ndarray, radial: np.ndarray | None = None) -> "SplineModel":
        """Copy with control points ``coeffs`` (ny, nx, 2) px and, if given, ``radial``
        (nr,) px."""
        r = self.radial if radial is None else np.asarray(radial, float).reshape(self.radial.shape)
        return SplineModel(self.base, self.xi, self.domain,
                           np.asarray(coeffs, float).reshape(self.coeffs.shape), self.image_size,
                           r, self.radial_range)

    def to_dict(self) -> dict:
        d = {"model": self.name, "image_size": list(self.image_size),
             "base": self.base.to_dict(), "xi": float(self.xi),
             "domain": list(self.domain), "coeffs": self.coeffs.tolist()}
        if self.radial.size:
            d.update(radial=self.radial.tolist(), radial_range=list(self.radial_range))
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SplineModel":
        try:
            return cls(model_from_dict(d["base"]), float(d["xi"]), tuple(d["domain"]),
                       np.asarray(d["coeffs"], float), tuple(d["image_size"]),
                       np.asarray(d.get("radial", []), float),
                       tuple(d.get("radial_range", (0.0, 1.0))))
        except ModelError:
            raise
        except (KeyError, TypeError, ValueError) as e:
            raise ModelError(f"bad {cls.name} model description: {type(e).__name__} {e}") from None
