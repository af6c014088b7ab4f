"""The one interface every camera model implements.

Conventions (ARCHITECTURE.md → Conventions):

* pixels ``(u, v)``: origin at the centre of the top-left pixel, u right, v down;
* a model frame in which rays are expressed; for central parametric models it is
  the camera frame (centre at the origin, z forward, x right, y down);
* rays: origin ``o`` and unit direction ``d``; ``X = o + λ d`` with λ > 0 in front.

Synopsis::

    origins, directions = model.unproject(pixels)    # (N, 2) -> (N, 3), (N, 3)
    pixels = model.project(points)                   # (N, 3) -> (N, 2), NaN if not imaged
    d = model.to_dict(); same = model_from_dict(d)   # JSON-safe, exact round trip

Where a model is undefined (outside its valid image area, a point it cannot see)
it returns NaN rows; it never extrapolates silently.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from importlib import import_module
from typing import ClassVar

import numpy as np

from core.errors import RaycalError

KINDS = ("central", "axial", "noncentral")


class ModelError(RaycalError):
    """Invalid model parameters or a malformed model description (one-line reason)."""


class CameraModel(ABC):
    """A camera as a set of rays, one per pixel.

    Subclasses are frozen dataclasses. Class attributes:

    * ``name``: registry name written by :meth:`to_dict` as ``"model"``;
    * ``kind``: one of :data:`KINDS` (an instance may override it, e.g. generic models).

    Every model carries ``image_size = (width, height)`` in pixels.
    """

    name: ClassVar[str] = ""
    kind: str = "central"
    image_size: tuple[int, int]

    # --- geometry -----------------------------------------------------------------
    @abstractmethod
    def unproject(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rays of image points.

        pixels: (N, 2) float, (u, v) in pixels.
        Returns (origins (N, 3), directions (N, 3) unit) in the model frame;
        rows are NaN where the model is undefined at that pixel.
        """

    @abstractmethod
    def project(self, points: np.ndarray) -> np.ndarray:
        """Image points of 3D points.

        points: (N, 3) in the model frame. Returns pixels (N, 2), NaN for points the
        camera does not image (behind it, outside its field of view).
        """

    def project_observed(self, points: np.ndarray, pixels: np.ndarray) -> np.ndarray:
        """(N, 2) images of points (N, 3), each the one nearest its observed pixel (N, 2).
        A model that images a point more than once (a line model with regions: both
        cameras of a stereo pair) overrides this; any other gives ``project(points)``."""
        return self.project(points)

    # --- parameters -----------------------------------------------------------------
    @abstractmethod
    def to_dict(self) -> dict:
        """JSON-safe description ``{"model": name, "image_size": [w, h], ...}``;
        :func:`core.models.model_from_dict` rebuilds an identical model."""

    @classmethod
    @abstractmethod
    def from_dict(cls, d: dict) -> "CameraModel":
        """Inverse of :meth:`to_dict`; raises :class:`ModelError` on bad input."""

    def in_image(self, pixels: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """(N,) bool: pixel lies inside the image rectangle (centre-of-pixel convention)."""
        p = np.asarray(pixels, float).reshape(-1, 2)
        w, h = self.image_size
        return (
            np.isfinite(p).all(axis=1)
            & (p[:, 0] >= -0.5 - margin) & (p[:, 0] <= w - 0.5 + margin)
            & (p[:, 1] >= -0.5 - margin) & (p[:, 1] <= h - 0.5 + margin)
        )


class ParametricModel(CameraModel):
    """A model with a flat parameter vector (for bundle adjustment and conversion).

    ``param_names`` lists the entries of :meth:`params`; ``with_params(vec)`` returns
    a copy with those values (validated, so an invalid vector raises ModelError).
    """

    param_names: ClassVar[tuple[str, ...]] = ()

    def params(self) -> np.ndarray:
        return np.array([float(getattr(self, n)) for n in self.param_names])

    @abstractmethod
    def with_params(self, vec: np.ndarray) -> "ParametricModel":
        """Copy of the model with parameter vector ``vec`` (len(param_names),)."""


def as_points(a: np.ndarray, dim: int, what: str) -> np.ndarray:
    """Validate and reshape an array of ``dim``-vectors to (N, dim) float64."""
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"{what} must be an array of numbers") from None
    if arr.ndim == 1 and arr.shape[0] == dim:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise ModelError(f"{what} must have shape (N, {dim}), got {np.shape(a)}")
    return arr


def normalize(v: np.ndarray) -> np.ndarray:
    """Rows of v scaled to unit length (NaN rows stay NaN, zero rows become NaN)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, v / n, np.nan)


def check_image_size(size) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in size)
    except (TypeError, ValueError, OverflowError):
        raise ModelError(f"image_size must be (width, height), got {size!r:.60}") from None
    if w <= 0 or h <= 0:
        raise ModelError(f"image_size must be positive, got {size!r}")
    return (w, h)


def check_finite(**values) -> None:
    """Raise ModelError naming the first parameter that is not a finite number."""
    for k, v in values.items():
        try:
            ok = np.all(np.isfinite(np.asarray(v, dtype=float)))
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ModelError(f"parameter {k} must be a finite number, got {v!r}")


# --- registry ------------------------------------------------------------------------
_REGISTRY: dict[str, type[CameraModel]] = {}
#: models whose module is imported on first use (they need scipy's spatial and
#: interpolation code, which a parametric-only script or command never loads)
_LAZY = {"generic": "core.models.generic", "spline-central": "core.models.spline",
         "spline-axial": "core.models.spline_lines", "spline-noncentral": "core.models.spline_lines"}


def register(cls: type[CameraModel]) -> type[CameraModel]:
    """Class decorator: make ``cls`` loadable by :func:`model_from_dict` under ``cls.name``."""
    if not cls.name or cls.name in _REGISTRY:
        raise RuntimeError(f"model name {cls.name!r} missing or registered twice")
    _REGISTRY[cls.name] = cls
    return cls


def model_from_dict(d: dict) -> CameraModel:
    """Rebuild any registered model from its :meth:`CameraModel.to_dict` output."""
    if not isinstance(d, dict) or "model" not in d:
        raise ModelError("model description must be a dict with a 'model' entry")
    name = d["model"] if isinstance(d["model"], str) else None
    if name in _LAZY and name not in _REGISTRY:
        import_module(_LAZY[name])
    cls = _REGISTRY.get(name)
    if cls is None:
        raise ModelError(f"unknown model {d['model']!r}; known: {', '.join(registered_models())}")
    return cls.from_dict(d)


def registered_models() -> tuple[str, ...]:
    return tuple(sorted(set(_REGISTRY) | set(_LAZY)))
