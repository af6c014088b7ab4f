"""Machinery shared by the parametric models: validated fields, JSON I/O, root finding.

A parametric model is a frozen dataclass whose fields are plain Python floats
(the parameters, plus optional extras such as ``theta_max``) and ``image_size``.
:class:`FieldModel` gives every such model the same ``to_dict``/``from_dict``/
``with_params`` behaviour:

    d = model.to_dict()        # {"model": name, <field>: float | None, "image_size": [w, h]}
    model_from_dict(json.loads(json.dumps(d))) == model      # exact (floats written by repr)
    model.with_params(model.params()) == model
"""
from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from typing import Callable, ClassVar

import numpy as np

from .base import ModelError, ParametricModel, as_points, check_image_size

EPS = float(np.finfo(float).eps)


def as_float(name: str, value) -> float:
    """A finite real number as a plain Python float, else ModelError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ModelError(f"parameter {name} must be a number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ModelError(f"parameter {name} must be a finite number, got {value!r}")
    return x


def as_image_size(size) -> tuple[int, int]:
    """(width, height) of positive integers (integral floats accepted), else ModelError."""
    if size is None:
        raise ModelError("image_size (width, height) is required")
    try:
        items = list(size)
    except TypeError:
        raise ModelError(f"image_size must be (width, height), got {size!r}") from None
    for x in items:
        if isinstance(x, bool) or not isinstance(x, numbers.Real) or not float(x).is_integer():
            raise ModelError(f"image_size must be two integers, got {size!r}")
    return check_image_size(items)


class FieldModel(ParametricModel):
    """Base of the parametric dataclasses: field validation and (de)serialisation.

    Subclasses set ``param_names`` (the optimised parameters, in order) and may set
    ``optional_names`` (float fields that may be None, not part of ``params()``).
    Their ``__post_init__`` calls :meth:`_init_fields` and then checks ranges.
    """

    optional_names: ClassVar[tuple[str, ...]] = ()

    def _init_fields(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "image_size":
                v = as_image_size(v)
            elif f.name in self.optional_names and v is None:
                continue
            else:
                v = as_float(f.name, v)
            object.__setattr__(self, f.name, v)

    def to_dict(self) -> dict:
        d = {"model": self.name}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            d[f.name] = list(v) if f.name == "image_size" else v
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "FieldModel":
        if not isinstance(d, dict):
            raise ModelError(f"{cls.name} model description must be a dict")
        if d.get("model") != cls.name:
            raise ModelError(f"expected model {cls.name!r}, got {d.get('model')!r}")
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = sorted(set(d) - set(names) - {"model"})
        if unknown:
            raise ModelError(f"{cls.name} model: unknown entries {', '.join(unknown)}")
        missing = [f.name for f in dataclasses.fields(cls) if f.name not in d
                   and f.default is dataclasses.MISSING]
        if missing:
            raise ModelError(f"{cls.name} model: missing entries {', '.join(missing)}")
        return cls(**{k: d[k] for k in names if k in d})

    def with_params(self, vec: np.ndarray) -> "FieldModel":
        v = np.asarray(vec, dtype=float).reshape(-1)
        if v.shape[0] != len(self.param_names):
            raise ModelError(f"{self.name} model has {len(self.param_names)} parameters "
                             f"({', '.join(self.param_names)}), got {v.shape[0]}")
        return dataclasses.replace(self, **{n: float(x) for n, x in zip(self.param_names, v)})

    # for the models with a focal length (fx, fy) px and principal point (cx, cy) px
    def _to_pixels(self, xd: np.ndarray, yd: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """(N, 2) pixels of distorted normalised coordinates xd, yd (N,); NaN where not ok."""
        uv = np.stack([self.fx * xd + self.cx, self.fy * yd + self.cy], axis=1)
        uv[~ok] = np.nan
        return uv

    def _from_pixels(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distorted normalised coordinates (xd, yd) (N,) of pixels (N, 2); NaN outside
        the image."""
        q = as_points(pixels, 2, "pixels")
        inside = self.in_image(q)
        return (np.where(inside, (q[:, 0] - self.cx) / self.fx, np.nan),
                np.where(inside, (q[:, 1] - self.cy) / self.fy, np.nan))


@functools.lru_cache(maxsize=4)
def _base_grid(scale: float) -> np.ndarray:
    """The dense and log-spaced sample points of (0, scale] (read only)."""
    g = np.concatenate([np.linspace(0.0, scale, 4097)[1:], np.geomspace(scale * 1e-12, scale, 600)])
    g.setflags(write=False)
    return g


def smallest_positive_root(coeffs: list[float], scale: float = 1e4) -> float:
    """Smallest s > 0 where the polynomial ``p(s) = sum(c_i s**i)`` stops being positive.

    coeffs: ascending coefficients with ``coeffs[0] > 0`` (a derivative that starts
    positive). Returns ``inf`` when p stays positive for every s > 0.

    Robust to coefficients of wildly different size (where companion-matrix roots
    lose the small roots): p is evaluated on a dense grid of [0, scale] joined with
    the real roots of p and p' (a negative dip has a minimum there), the first
    non-positive value is bracketed and refined by bisection to a relative 1e-15 (a
    plain loop: scipy.optimize takes half a second to import); beyond ``scale``
    the root of a polynomial tending to -inf is found by doubling.
    """
    c = np.asarray(coeffs, dtype=float)
    if c[0] > 0 and np.all(c[1:] >= 0):
        return math.inf                     # p(s) ≥ c0 > 0 for every s > 0
    poly = np.polynomial.Polynomial(c)
    cands = []
    with np.errstate(all="ignore"):
        for q in (poly, poly.deriv()):
            # drop negligible top coefficients (their roots lie beyond 1e50): they
            # would overflow the companion matrix
            z = q.coef.copy()
            z[np.abs(z) < 1e-200 * np.abs(z).max()] = 0.0
            z = np.trim_zeros(z, "b")
            if len(z) > 1:
                z = np.polynomial.Polynomial(z).roots()
                z = z[np.isfinite(z) & (np.abs(np.imag(z)) <= 1e-9 * (1 + np.abs(z)))].real
                cands.extend(z[z > 0])
        # sorted (repeats are harmless below; np.unique would import numpy.ma on first use)
        grid = np.sort(np.concatenate([_base_grid(scale), np.asarray(cands, dtype=float)]))
        vals = poly(grid)

        def p(s):
            return float(poly(s))

        bad = np.flatnonzero(~(vals > 0))
        if bad.size:
            i = bad[0]
            lo = grid[i - 1] if i > 0 else 0.0
            if vals[i] == 0 or lo == grid[i]:
                return float(grid[i])
            return _bisect(p, lo, grid[i])
        lead = np.trim_zeros(c, "b")[-1]
        if lead > 0:
            return math.inf
        lo, hi = grid[-1], 2 * grid[-1]
        while p(hi) > 0:
            lo, hi = hi, 2 * hi
            if not math.isfinite(hi):
                return math.inf
        return _bisect(p, lo, hi)


def _bisect(p: Callable[[float], float], lo: float, hi: float) -> float:
    """The sign change of p in [lo, hi] (p(lo) > 0 ≥ p(hi)), to a relative 1e-15."""
    while hi - lo > 1e-15 * hi:
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if p(mid) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def solve_increasing(g: Callable[[np.ndarray], np.ndarray], dg: Callable[[np.ndarray], np.ndarray],
                     y: np.ndarray, hi: np.ndarray, tol: float, max_iter: int = 200) -> np.ndarray:
    """Solve ``g(x) = y`` for x in [0, hi], g increasing on [0, hi] with g(0) = 0.

    Newton's method safeguarded by bisection, as Numerical Recipes' ``rtsafe``: a
    bisection step is taken whenever Newton would leave the shrinking bracket or
    fails to halve the step before last, so it converges even where g' ≈ 0.

    y, hi: (N,) with 0 <= y <= g(hi) and hi finite. Returns x (N,); NaN where no
    convergence (``|Δx| <= tol · max(1, |x|)`` or ``|g(x) - y| <= 2 ε |y|``)
    within ``max_iter`` iterations.
    """
    y = np.asarray(y, dtype=float)
    lo = np.zeros_like(y)
    hi = np.array(hi, dtype=float, copy=True)
    x = np.clip(y, lo, hi)
    dx_old = hi - lo                                  # step before the last one
    dx = dx_old.copy()
    done = np.zeros(y.shape, dtype=bool)
    for _ in range(max_iter):
        r = g(x) - y
        lo = np.where(r <= 0, x, lo)
        hi = np.where(r >= 0, x, hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = r / dg(x)
        xn = x - newton
        # bisect when Newton leaves the bracket or does not halve the step (cycles)
        bisect = ~((xn >= lo) & (xn <= hi)) | ~(2 * np.abs(newton) <= np.abs(dx_old))
        step = np.where(bisect, x - 0.5 * (lo + hi), newton)
        xn = x - step
        dx_old, dx = dx, step
        # converged: step below tol, or residual at rounding level (where g' ≈ 0 the
        # last bits of x oscillate without changing g(x) - y beyond an ulp of y)
        conv = ((np.abs(step) <= tol * np.maximum(1.0, np.abs(x)))
                | (np.abs(r) <= 2 * EPS * np.abs(y)) | (r == 0))
        x = np.where(done, x, xn)
        done |= conv
        if done.all():
            break
    return np.where(done, x, np.nan)


def scaled_points(points: np.ndarray) -> np.ndarray:
    """Points (N, 3) rescaled per row to max |coordinate| = 1 (NaN rows for X = 0 or
    non-finite X): the same rays for a central model, without overflow in norms."""
    P = as_points(points, 3, "points")
    m = np.max(np.abs(P), axis=1, keepdims=True)
    good = np.isfinite(P).all(axis=1, keepdims=True) & (m > 0)
    with np.errstate(all="ignore"):
        return np.where(good, P / np.where(good, m, 1.0), np.nan)


def quiet(method):
    """Decorator: evaluate ``method`` with numpy floating-point warnings off.

    project/unproject compute on every row and then set the rows outside the
    valid domain to NaN; the overflow or 0/0 of those rows is expected.
    """
    @functools.wraps(method)
    def wrapper(*args, **kwargs):
        with np.errstate(all="ignore"):
            return method(*args, **kwargs)
    return wrapper
