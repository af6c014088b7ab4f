"""What a calibration engineer reads first about a calibration: the parameters with
their standard errors, a generic model's summary, and the per-image reprojection RMS.

Synopsis::

    rows = parameter_table(cal)          # [ParameterRow("fx", 290.1, 0.42), ...]
    s = generic_summary(cal.model)       # GenericSummary(kind, n_rays, fov_deg, ...)
    rms = per_image_rms(cal)             # {image id: RMS px (flagged outliers left out)}

Standard errors are √diag of the marginal covariance σ²(JᵀJ)⁻¹ that
:func:`core.calib.uncertainty.parameter_covariance` computes for parametric fits
(poses marginalised, σ estimated from the residuals).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.calib.errors import CalibrationError
from core.calib.imagemaps import calibrated_outline
from core.calib.record import ParametricRecord

#: sample spacing (px) of the calibrated-area fraction
AREA_STEP = 8


@dataclass(frozen=True)
class ParameterRow:
    """name; value (the model's unit: px for focal lengths and centres, none for
    distortion); std: its standard error (NaN when no covariance was recorded)."""

    name: str
    value: float
    std: float


@dataclass(frozen=True)
class GenericSummary:
    """kind; n_rays: calibrated pixels; center (3,) (central) or None; axis: ((3,) point,
    (3,) unit direction) (axial) or None; fov_deg: twice the largest angle of a
    calibrated ray to their mean direction; area_fraction: part of the image inside
    the calibrated area. Centre and axis are in the model frame (target units)."""

    kind: str
    n_rays: int
    center: np.ndarray | None
    axis: tuple | None
    fov_deg: float
    area_fraction: float


def parameter_table(cal) -> list[ParameterRow]:
    """The model parameters of calibration ``cal`` with their standard errors.

    Parametric models: one row per ``param_names`` entry; the std is NaN when the
    calibration has no ``ParametricRecord`` (loaded from an old session, say).
    CalibrationError for a model without a parameter vector (a generic model: use
    :func:`generic_summary`).
    """
    names = getattr(cal.model, "param_names", ())
    if not names:
        raise CalibrationError(f"the {getattr(cal.model, 'name', '?')} model has no parameter "
                               "vector; its summary is generic_summary()")
    values = np.asarray(cal.model.params(), float)
    std = np.full(len(names), np.nan)
    rec = cal.record
    if isinstance(rec, ParametricRecord) and tuple(rec.param_names) == tuple(names):
        std = np.sqrt(np.clip(np.diag(np.asarray(rec.covariance, float)), 0, None))
    return [ParameterRow(n, float(v), float(s)) for n, v, s in zip(names, values, std)]


def _fov_deg(directions: np.ndarray) -> float:
    """Twice the largest angle (deg) of the unit ``directions`` (N, 3) to their mean
    viewing direction (a 200° fisheye gives 200, where the widest pair would stop at 180)."""
    d = directions[np.isfinite(directions).all(axis=1)]
    if len(d) < 2:
        return float("nan")
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    m = d.mean(axis=0)
    if np.linalg.norm(m) < 1e-9:
        return 360.0
    return float(2 * np.degrees(np.arccos(np.clip((d @ (m / np.linalg.norm(m))).min(), -1, 1))))


def generic_summary(model) -> GenericSummary:
    """The summary of a generic model (``core.models.GenericModel``): kind, rays,
    centre or axis, field of view and calibrated area."""
    if not hasattr(model, "directions") or not hasattr(model, "pixels"):
        raise CalibrationError(f"the {getattr(model, 'name', '?')} model is not a generic ray table")
    axis = None
    if model.kind == "axial":
        a = np.asarray(model.axis_dir, float)
        axis = (np.asarray(model.axis_point, float), a / np.linalg.norm(a))
    center = np.asarray(model.center, float) if model.kind == "central" else None
    return GenericSummary(model.kind, len(model.pixels), center, axis,
                          _fov_deg(np.asarray(model.directions, float)),
                          calibrated_outline(model, AREA_STEP)[0])


def per_image_rms(cal, image_ids=None) -> dict:
    """image id → reprojection RMS px of that image's observations used in the fit
    (flagged outliers left out, as ``Calibration.rms_px``); NaN when none is left.
    image_ids: the images (default: every image with residuals, in the calibration's order)."""
    ids = list(cal.residuals_px) if image_ids is None else list(image_ids)
    return {iid: cal.rms_px(image_ids=[iid]) for iid in ids if iid in cal.residuals_px}


def worst_images(rms: dict, threshold_px: float) -> list[str]:
    """The images of ``rms`` (id → px) whose RMS exceeds ``threshold_px``, worst first."""
    if not np.isfinite(threshold_px) or threshold_px < 0:
        raise CalibrationError(f"the rejection threshold must be a non-negative px value, "
                               f"got {threshold_px!r}")
    over = [(v, k) for k, v in rms.items() if np.isfinite(v) and v > threshold_px]
    return [k for _v, k in sorted(over, reverse=True)]
