"""What a calibration run found besides its model and poses: typed records.

:class:`ChainRecord` holds the figures of a generic calibration (the reference grid,
the overlap matrix, the linear start's spectrum and verdict, the flagged pixels of the
trust warnings, the problem's size); :class:`ParametricRecord` those of a parametric fit
(the parameter covariance). ``Calibration.record`` is one of them (or None).

Frames and shapes: pixels (n, 2) px; ``overlap`` (K, K) int, the pixels seen by both
grids i and j of ``overlap_ids`` (K,); ``areas_px2`` (K,) px² of the grids' convex hulls.

Serialisation: ``to_dict()`` gives the flat dict sessions and reports store (numpy arrays
left as arrays, fields that are None omitted), and :func:`record_from_dict` reads it
back; the keys are the field names, except the requested kind's own ill-conditioned
linear spectrum, stored as ``"<kind>_singular_values"`` and ``"<kind>_nullity"``.

Synopsis::

    cal.record.reference, cal.record.pipeline, cal.record.overlap
    d = cal.record.to_dict(); same = record_from_dict(d)
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


def _array(v):
    return None if v is None else np.asarray(v, float)


def _ids(v):
    return tuple(str(i) for i in v)


@dataclass(frozen=True)
class ChainRecord:
    """Figures of one generic calibration run (:func:`core.calib.chain.calibrate_generic`).

    reference / suggested_reference: image id of the reference grid used / suggested;
    overlap (K, K) int with overlap_ids (K,) and areas_px2 (K,): the table's geometry;
    planar: planar targets; requested_kind / kind: the kind asked for / of the result;
    pixel_mode: "exact" or "interpolate" (the pixel table that was built);
    pipeline: one line naming the start and the stages run; init_method: the start's
    method; init_grids: the grids of the linear start; init_gap: smallest / second
    singular value of the axial / non-central start; init_error: why the requested
    kind's linear start failed; singular_values (n,), nullity: the start's spectrum;
    linear_singular_values, linear_nullity: the requested kind's own ill-conditioned
    system when the run fell back to central (docs/algorithms.md §5.6); verdict: "central",
    "near-central", "axial", "noncentral"; units_per_px: target units per pixel;
    pushbroom: the pushbroom start's fit (track, fy, cy, velocity, spread_px);
    n_suspects: observations kept out of the start as locally inconsistent;
    flips_requested / flipped: image ids asked / actually flipped; mirror: the mirror
    convention applied; fixed_line_pixels, short_spread_pixels, minimal_ray_pixels
    (n, 2): pixels flagged by the trust warnings (:mod:`core.calib.diagnostics`);
    n_rays: calibrated rays; n_params / n_residuals: size of the final bundle
    adjustment (None without it); n_not_projected: used observations without a
    reprojection; chain_order: image ids in the order they were posed.
    """

    reference: str
    suggested_reference: str
    overlap: np.ndarray
    overlap_ids: tuple[str, ...]
    areas_px2: np.ndarray
    planar: bool
    requested_kind: str
    pixel_mode: str
    kind: str
    pipeline: str
    n_rays: int
    n_not_projected: int
    chain_order: tuple[str, ...]
    flips_requested: tuple[str, ...] = ()
    flipped: tuple[str, ...] = ()
    mirror: bool = False
    n_params: int | None = None
    n_residuals: int | None = None
    init_method: str | None = None
    init_grids: tuple[str, ...] | None = None
    init_gap: float | None = None
    init_error: str | None = None
    singular_values: np.ndarray | None = None
    nullity: int | None = None
    linear_singular_values: np.ndarray | None = None
    linear_nullity: int | None = None
    verdict: str | None = None
    units_per_px: float | None = None
    pushbroom: dict | None = None
    n_suspects: int | None = None
    fixed_line_pixels: np.ndarray | None = None
    short_spread_pixels: np.ndarray | None = None
    minimal_ray_pixels: np.ndarray | None = None

    def to_dict(self) -> dict:
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            key = f.name
            if key.startswith("linear_"):
                key = f"{self.requested_kind}_{key[len('linear_'):]}"
            out[key] = list(v) if isinstance(v, tuple) else v
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "ChainRecord":
        kind = str(d["requested_kind"])
        own = {"linear_singular_values": d.get(f"{kind}_singular_values"),
               "linear_nullity": d.get(f"{kind}_nullity")}
        names = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in names}
        kw.update({k: v for k, v in own.items() if v is not None})
        for k in ("overlap_ids", "chain_order", "flips_requested", "flipped", "init_grids"):
            if kw.get(k) is not None:
                kw[k] = _ids(kw[k])
        for k in ("areas_px2", "singular_values", "linear_singular_values",
                  "fixed_line_pixels", "short_spread_pixels", "minimal_ray_pixels"):
            kw[k] = _array(kw.get(k))
        kw["overlap"] = np.asarray(kw["overlap"], np.int64)
        return cls(**kw)


@dataclass(frozen=True)
class ParametricRecord:
    """Figures of a parametric fit (:func:`core.calib.parametric.calibrate_parametric`).

    covariance (n, n): marginal covariance of the model parameters, in the order of
    param_names (n,) (:mod:`core.calib.uncertainty`); sigma_px: the noise σ (px) it is
    scaled by; n_params: number of model parameters (n).
    """

    covariance: np.ndarray
    sigma_px: float
    n_params: int
    param_names: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"covariance": self.covariance, "sigma_px": self.sigma_px,
                "n_params": self.n_params, "param_names": list(self.param_names)}

    @classmethod
    def from_dict(cls, d: dict) -> "ParametricRecord":
        return cls(np.asarray(d["covariance"], float), float(d["sigma_px"]),
                   int(d["n_params"]), _ids(d["param_names"]))


@dataclass(frozen=True)
class SplineRecord:
    """Figures of a smooth-model fit (:func:`core.calib.spline.calibrate_spline`).

    start: the parametric model it started from, start_rms_px its RMS; knots: (nx, ny)
    control points; cv_curve: knots across x → inner cross-validation RMS px (empty when
    the knots were given); smoothness: the curvature weight; n_params / n_residuals: size
    of the bundle adjustment.
    """

    start: str
    start_rms_px: float
    knots: tuple[int, int]
    cv_curve: dict
    smoothness: float
    n_params: int
    n_residuals: int

    def to_dict(self) -> dict:
        return {"spline_start": self.start, "start_rms_px": self.start_rms_px,
                "knots": list(self.knots),
                "cv_curve": {str(k): float(v) for k, v in self.cv_curve.items()},
                "smoothness": self.smoothness, "n_params": self.n_params,
                "n_residuals": self.n_residuals}

    @classmethod
    def from_dict(cls, d: dict) -> "SplineRecord":
        return cls(str(d["spline_start"]), float(d["start_rms_px"]),
                   tuple(int(k) for k in d["knots"]),
                   {int(k): float(v) for k, v in d["cv_curve"].items()},
                   float(d["smoothness"]), int(d["n_params"]), int(d["n_residuals"]))


def record_from_dict(d: dict) -> ChainRecord | ParametricRecord | SplineRecord | None:
    """The record a ``to_dict()`` gave (None for an empty dict)."""
    if not d:
        return None
    if "covariance" in d:
        return ParametricRecord.from_dict(d)
    if "spline_start" in d:
        return SplineRecord.from_dict(d)
    return ChainRecord.from_dict(d)
