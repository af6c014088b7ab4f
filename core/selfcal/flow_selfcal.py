"""Generic self-calibration of a central camera from flow curves (docs/algorithms.md §8):
the entry point of the GUI step and of ``raycal selfcal``.

    from core.selfcal import self_calibrate_flow
    res = self_calibrate_flow([rot1, rot2, trans], (640, 480), progress=cb, cancel=ev)
    res.model            # GenericModel (central, centre at the origin) or None (affine only)
    res.ambiguity        # "rotation": up to a global rotation; "affine": up to a 3×3 transform
    res.report()         # JSON-safe dict

The motion kinds choose the algorithm (:func:`.flow_checks.plan_motions`): two rotations
and a translation → the metric algorithm (:mod:`.flow_metric`); translations only → the
affine one; anything else is refused with the reason. The affine path (``res.path``):
exactly 4 translations that carry their flows (``MotionFlow.tracing``, as
:func:`.flow.motion_flows` gives them) → "traced", the curves traced through the points
the construction needs (:mod:`.flow_traced`: the flows and the FOEs, each refined from where
it is, e.g. where the user moved it; not the hop-chain curves); otherwise → "curves", the given curves
(:func:`.flow_affine.solve_affine`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..jobs import Reporter
from ..models.generic import GenericModel
from .flow_affine import solve_affine
from .flow_checks import metric_warnings, plan_motions
from .errors import SelfCalibrationError
from .flow_curves import MotionFlow
from .flow_metric import solve_metric
from .flow_traced import traced_affine


@dataclass(frozen=True)
class FlowSelfCalibration:
    """The result of :func:`self_calibrate_flow`.

    model: a central GenericModel of the rays (metric), or None (affine only);
    ambiguity: "rotation" or "affine"; pixels (N, 2) px, directions (N, 3) unit (metric:
    frame of :mod:`.flow_metric`; affine: true rays ~ A @ d for one 3×3 A);
    alpha: angle between the rotation axes (rad) or None; thetas: {rotation name: Θ per hop
    rad}; h, d: π₁ distance and inter-axis distance (reference-circle units) or None;
    residuals: per step; warnings: reasons the result may be poor; path: "metric",
    "traced" or "curves" (module docstring).
    """

    model: GenericModel | None
    ambiguity: str
    pixels: np.ndarray
    directions: np.ndarray
    alpha: float | None = None
    thetas: dict = field(default_factory=dict)
    h: float | None = None
    d: float | None = None
    warnings: tuple[str, ...] = ()
    residuals: dict = field(default_factory=dict)
    path: str = "metric"

    def report(self) -> dict:
        """A JSON-safe summary (angles in degrees)."""
        def num(x):
            return None if x is None or not np.isfinite(x) else float(x)

        return {"algorithm": "metric" if self.ambiguity == "rotation" else "affine",
                "path": self.path, "ambiguity": self.ambiguity, "rays": int(len(self.pixels)),
                "alpha_deg": num(None if self.alpha is None else np.degrees(self.alpha)),
                "theta_deg": {k: num(np.degrees(v)) for k, v in self.thetas.items() if v is not None},
                "h": num(self.h), "d": num(self.d), "warnings": list(self.warnings),
                "residuals": {k: num(v) for k, v in self.residuals.items()},
                "model": None if self.model is None else self.model.name}


def _model(pixels: np.ndarray, directions: np.ndarray, image_size) -> tuple[GenericModel, np.ndarray, np.ndarray]:
    _, keep = np.unique(pixels, axis=0, return_index=True)
    keep = np.sort(keep)
    px, d = pixels[keep], directions[keep]
    model = GenericModel(px, np.zeros_like(d), d, tuple(image_size), kind="central", center=np.zeros(3))
    return model, px, d


def self_calibrate_flow(motions: Sequence[MotionFlow], image_size, *, progress=None,
                        cancel=None) -> FlowSelfCalibration:
    """Rays of a central camera from the flow curves of pure rotations and translations.

    motions: MotionFlow's (kind "rotation" with centre pixels and closed hop chains, or
    "translation" with FOEs); image_size: (width, height) px. progress(done, total,
    message) and cancel as in core.jobs. SelfCalibrationError (one line) on degenerate
    or insufficient motions.
    """
    try:
        return _solve(motions, image_size, progress, cancel)
    except np.linalg.LinAlgError as e:
        raise SelfCalibrationError(f"the solver failed on these flow curves (numerically degenerate: {e})") from None


def _solve(motions, image_size, progress, cancel) -> FlowSelfCalibration:
    plan = plan_motions(motions, image_size)
    rep = Reporter(progress, cancel, total=3 if plan.algorithm == "metric" else 1)
    rep.check()
    if plan.algorithm == "affine":
        tr = plan.translations
        traced = len(tr) == 4 and all(t.tracing is not None for t in tr)
        try:
            res = traced_affine(tr, [[t.tracing] for t in tr], rep=rep) if traced else solve_affine(tr, rep=rep)
        except SelfCalibrationError as e:
            if traced or len(tr) != 4:
                raise
            raise SelfCalibrationError(f"{e}; 4 translations calibrate on the traced path, which needs their "
                                       "image flows: compute the flow curves from the images") from None
        return FlowSelfCalibration(None, "affine", res.pixels, res.directions,
                                   warnings=plan.warnings + res.warnings, residuals=res.residuals,
                                   path="traced" if traced else "curves")
    res = solve_metric(plan.rot1, plan.rot2, plan.translations, rep=rep)
    model, px, d = _model(res.pixels, res.directions, image_size)
    warn = plan.warnings + res.warnings + tuple(metric_warnings(res.alpha))
    return FlowSelfCalibration(model, "rotation", px, d, res.alpha,
                               {plan.rot1.name: res.theta1, plan.rot2.name: res.theta2},
                               res.h, res.d, warn, res.residuals)
