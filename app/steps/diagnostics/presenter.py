"""Calibration diagnostics, the state and the calls: the model's parameters with their
standard errors (or a generic model's summary), the per-image error chart and its
threshold rejection (one undoable edit), the binned residual map, the detections'
coverage, the uncertainty and difference maps (computed in the background), and the
3D scene (boards, rays, frustum) camera- or board-centred.

    p = DiagnosticsPresenter(ctx)
    p.set_model("fisheye")              # default: the model in use
    p.parameter_rows()                  # [(name, value, std, unit), ...]
    p.reject_above(0.5)                 # the images over 0.5 px, rejected as one undo step
    p.compute_maps("pinhole")           # a JobControl job: uncertainty + difference maps
"""
from __future__ import annotations

import dataclasses

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.job_control import JobControl
from app.steps.chaining.scene import scene_fields
from app.steps.coverage import detections_coverage
from app.undo import push_edit
from core.calib.frustum import centre_ray, frustum, into_frame
from core.calib.errors import CalibrationError
from core.calib.imagemaps import binned_residuals, projection_difference
from core.calib.intrinsics import generic_summary, parameter_table, per_image_rms, worst_images
from core.calib.bundle_uncertainty import bundle_covariance, frames_uncertainty, spline_covariance
from core.calib.parametric import Observations
from core.calib.record import ParametricRecord, SplineRecord
from core.calib.uncertainty import projection_uncertainty
from core.edits import EditError, RejectImage
from core.matches import REJECTED
from core.synth.maps import camera_frame

NO_COVARIANCE_TABLE = ("a per-pixel ray table has no projection uncertainty: each pixel's ray is "
                       "fitted to its own grid points alone, with no parameters shared between "
                       "pixels to propagate noise through. See the Residual map for the fit and "
                       "Coverage for the pixels with rays; spline-central gives a smooth model "
                       "with an uncertainty map.")
PX_PARAMS = {"fx", "fy", "cx", "cy", "f", "x0", "y0", "r"}
MAP_STEP_PX = 16


def unit_of(name: str) -> str:
    return "px" if name in PX_PARAMS else ""


class DiagnosticsPresenter(QObject):
    """Signals: ``changed`` (another model chosen here), ``open_image(image_id)`` (show it in
    Review); the maps job's are those of ``control`` (``finished(dict)`` …)."""

    changed = Signal()
    open_image = Signal(str)

    def __init__(self, ctx, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        self.name: str | None = None
        self.maps: dict = {}
        self.control = JobControl(ctx.runner, self)
        self.control.finished.connect(self._maps_done)
        self.control.failed.connect(lambda m: self.ctx.error(f"maps failed: {m}"))

    # --- the model shown ------------------------------------------------------------------
    def model_names(self) -> list[str]:
        return list(self.ctx.state.calibrations)

    def calibration(self):
        """(name, Calibration) shown: the one chosen here, else the model in use."""
        st = self.ctx.state
        if self.name in st.calibrations:
            return self.name, st.calibrations[self.name]
        return st.chosen_calibration()

    def set_model(self, name: str | None) -> None:
        if name != self.name:
            self.name = name
            self.maps = {}
            self.changed.emit()

    # --- intrinsics ------------------------------------------------------------------------
    def parameter_rows(self) -> list[tuple]:
        """(name, value, std, unit) of a parametric model's parameters; of a generic
        model, its summary figures (std NaN: a ray table records no covariance)."""
        _n, cal = self.calibration()
        if cal is None:
            return []
        if hasattr(cal.model, "directions"):
            s, nan = generic_summary(cal.model), float("nan")
            rows = [("kind", s.kind, nan, ""), ("calibrated rays", float(s.n_rays), nan, "")]
            if s.center is not None:
                rows += [(f"centre {a}", float(x), nan, "target units") for a, x in zip("xyz", s.center)]
            return rows + [("field of view", s.fov_deg, nan, "°"),
                           ("calibrated area", 100 * s.area_fraction, nan, "% of the image")]
        if isinstance(cal.record, SplineRecord):
            return spline_rows(cal)
        if not getattr(cal.model, "param_names", ()):
            return []
        return [(r.name, r.value, r.std, unit_of(r.name)) for r in parameter_table(cal)]

    def summary_lines(self) -> list[str]:
        """Lines on the shown model: fit figures, σ, and a generic model's summary."""
        name, cal = self.calibration()
        if cal is None:
            return []
        lines = [f"<b>{name}</b> ({cal.kind}): RMS {cal.rms_px():.3f} px over "
                 f"{cal.n_observations()} observations of {len(cal.image_ids)} images"]
        if isinstance(cal.record, ParametricRecord):
            lines.append(f"noise σ {cal.record.sigma_px:.3f} px (from the residuals); standard "
                         "errors are √diag σ²(JᵀJ)⁻¹, poses marginalised")
        elif isinstance(cal.record, SplineRecord):
            r = cal.record
            lines.append(f"smooth generic model: the {r.start} start (RMS {r.start_rms_px:.3f} px) "
                         f"plus a {r.knots[0]}×{r.knots[1]}-knot cubic B-spline correction, "
                         f"smoothness {r.smoothness:g}; its uncertainty is mapped in "
                         "Uncertainty / difference (the control points are too many to list)")
        elif getattr(cal.model, "param_names", ()):
            lines.append("no covariance recorded: standard errors unknown (calibrate again)")
        if hasattr(cal.model, "directions"):
            s = generic_summary(cal.model)
            where = (f"centre ({', '.join(f'{x:.4g}' for x in s.center)})" if s.center is not None
                     else f"axis through ({', '.join(f'{x:.4g}' for x in s.axis[0])}) along "
                          f"({', '.join(f'{x:.3f}' for x in s.axis[1])})" if s.axis is not None
                     else "no common centre or axis")
            lines += [f"generic {s.kind} model: {s.n_rays} calibrated rays, {where} "
                      f"(frame {cal.frame}, target units)",
                      f"field of view {s.fov_deg:.1f}°; calibrated area "
                      f"{100 * s.area_fraction:.1f} % of the image"]
        return lines

    # --- per-image errors --------------------------------------------------------------
    def per_image(self) -> tuple[list[str], list[float], set[str]]:
        """(image ids in the set's order, RMS px under the shown model, ids rejected since)."""
        _n, cal = self.calibration()
        if cal is None:
            return [], [], set()
        ms = self.ctx.state.matches
        rms = per_image_rms(cal, [i for i in ms.ids() if i in cal.residuals_px])
        rejected = {i for i in rms if ms[i].status == REJECTED}
        return list(rms), list(rms.values()), rejected

    def reject_above(self, threshold_px: float) -> list[str]:
        """Reject every accepted image whose RMS exceeds ``threshold_px``, as one undo step;
        the ids rejected (worst first)."""
        ids, rms, rejected = self.per_image()
        try:
            worst = [i for i in worst_images(dict(zip(ids, rms)), threshold_px) if i not in rejected]
        except CalibrationError as e:
            self.ctx.error(str(e))
            return []
        if not worst:
            self.ctx.info(f"no image above {threshold_px:.3f} px")
            return []
        stack = self.ctx.state.undo_stack
        stack.beginMacro(f"reject {len(worst)} image(s) above {threshold_px:.3f} px")
        try:
            for iid in worst:
                push_edit(self.ctx.state, RejectImage(iid), iid)
        except EditError as e:
            self.ctx.error(str(e))
        finally:
            stack.endMacro()
        self.ctx.info(f"rejected {len(worst)} image(s) above {threshold_px:.3f} px "
                      "(Ctrl+Z undoes it); calibrate again to update the model")
        return worst

    # --- maps over the image ---------------------------------------------------------------
    def residual_map(self, cell_px: float):
        """(BinnedResiduals of every used observation under the shown model, model name)."""
        name, cal = self.calibration()
        if cal is None:
            return None, None
        ms, P, R = self.ctx.state.matches, [], []
        for iid, r in cal.residuals_px.items():
            if iid in ms.images and len(r) == len(ms[iid]):   # not a calibration of other matches
                n = len(r)
                used = (np.asarray(cal.used.get(iid, np.ones(n, bool)), bool)
                        & ~np.asarray(cal.outliers.get(iid, np.zeros(n, bool)), bool))
                P.append(ms[iid].pixels[used])
                R.append(np.asarray(r, float)[used])
        size = cal.model.image_size
        if not P:
            return binned_residuals(np.zeros((0, 2)), np.zeros((0, 2)), size, cell_px), name
        return binned_residuals(np.vstack(P), np.vstack(R), size, cell_px), name

    def coverage(self, cell_px: float):
        """The CoverageView of the accepted detections with the shown model's calibrated area."""
        return detections_coverage(self.ctx.state.matches, self.calibration()[1], cell_px)

    def compute_maps(self, other: str | None):
        """In the background: the shown model's projection uncertainty (:func:`uncertainty_job`)
        and its difference from model ``other`` (None: none)."""
        name, cal = self.calibration()
        if cal is None:
            return None
        cal_b = self.ctx.state.calibrations.get(other) if other and other != name else None
        uncertainty = uncertainty_job(cal, self.ctx.state.matches)   # reads the state here

        def work(progress, cancel):
            out = {"model": name, "other": other if cal_b is not None else None}
            progress(0, 2, "projection uncertainty")
            out.update(uncertainty())
            if cal_b is not None and not cancel.is_set():
                progress(1, 2, f"difference {name} − {other}")
                out["difference"] = projection_difference(cal.model, cal_b.model, step=MAP_STEP_PX)
            progress(2, 2, "done")
            return out

        return self.control.start(f"Maps of {name}", work)

    def _maps_done(self, maps: dict) -> None:
        if maps.get("model") == self.calibration()[0]:
            self.maps = maps
            self.changed.emit()

    def scene3d(self, centred: str = "camera") -> tuple[dict, list[str]]:
        """(the fields of ``widgets.view3d.Scene``, the image id of each grid): posed boards,
        observed rays and the frustum of the shown model, in its camera frame
        (``centred`` "camera") or in the first posed board's frame ("board")."""
        _n, cal = self.calibration()
        ms = self.ctx.state.matches
        ids = [i for i in cal.image_ids if i in ms.images]
        f = scene_fields(cal, ms, grids_in=set(ids), max_rays=1500)
        pts = [g for g in f["grids"] if len(g)]
        centre0, R0 = camera_frame(cal.model)
        depth = 0.6 * float(np.median([np.linalg.norm(g.mean(axis=0) - centre0) for g in pts])) if pts else 1.0
        try:
            f["frustum"] = (*frustum(cal.model, depth), centre_ray(cal.model, 1.5 * depth))
        except CalibrationError:
            f["frustum"] = None
        R, t = cal.pose(ids[0]) if centred == "board" and ids else (R0, centre0)
        f["grids"] = [into_frame(g, R, t) for g in f["grids"]]
        for key in ("ray_starts", "ray_ends"):
            f[key] = into_frame(f[key], R, t)
        if f["center"] is not None:
            f["center"] = into_frame(f["center"], R, t)[0]
        if f["axis"] is not None:
            f["axis"] = (into_frame(f["axis"][0], R, t)[0], np.asarray(f["axis"][1]) @ R)
        if f["frustum"] is not None:
            f["frustum"] = tuple(None if x is None else into_frame(x, R, t) for x in f["frustum"])
        # camera-centred: seen from behind and above the camera, image up (−y) up
        f["camera"] = (np.array([0.0, -2.5, -5.0]) * depth, np.array([0.0, 0.0, depth]),
                       np.array([0.0, -1.0, 0.0])) if centred == "camera" else None
        return f, ids

    def request_image(self, image_id: str) -> None:
        """Open ``image_id`` in Detection review."""
        if image_id in self.ctx.state.matches.images:
            self.open_image.emit(image_id)
            self.ctx.go_to("review")


def spline_rows(cal) -> list[tuple]:
    """(name, value, std NaN, unit) of a spline-central model: its start, knots, penalty
    and the base's parameters (the spline's control points are too many for a table)."""
    rec, base, nan = cal.record, cal.model.base, float("nan")
    rows = [("start (base) model", rec.start, nan, ""), ("start RMS", rec.start_rms_px, nan, "px"),
            ("knots across x", float(rec.knots[0]), nan, ""),
            ("knots across y", float(rec.knots[1]), nan, ""),
            ("smoothness", rec.smoothness, nan, ""), ("spline ξ", float(cal.model.xi), nan, "")]
    return rows + [(f"base {n}", float(v), nan, unit_of(n))
                   for n, v in zip(base.param_names, base.params())]


def uncertainty_job(cal, matches):
    """A call returning {"uncertainty": UncertaintyMap, "how": what it shows} or {"note":
    why there is none}: a parametric model's recorded covariance at camera-frame points
    (poses marginalised); a spline-central model's bundle covariance
    (:mod:`core.calib.bundle_uncertainty`: its parametric start's noise included, the point
    fixed to the boards as mrcal does) at the boards' median distance; none for a
    per-pixel ray table. The observations are read now (the call runs in a worker)."""
    if isinstance(cal.record, ParametricRecord):
        return lambda: {"uncertainty": projection_uncertainty(cal.model, cal.record.covariance,
                                                              step=MAP_STEP_PX),
                        "how": "a camera-frame point, poses marginalised"}
    if not isinstance(cal.record, SplineRecord):
        return lambda: {"note": NO_COVARIANCE_TABLE if hasattr(cal.model, "directions")
                        else "no parameter covariance for this model (old sessions record none: "
                             "calibrate again)"}
    ids = set(cal.image_ids)
    obs = Observations.from_matches(matches, exclude=[i for i in matches.ids() if i not in ids])
    if obs.image_ids != tuple(cal.image_ids):
        return lambda: {"note": "the detections changed since this model was calibrated: "
                                "calibrate again for its uncertainty"}
    centres = [cal.R[k] @ obs.points[obs.image_index == k].mean(axis=0) + cal.t[k]
               for k in range(len(obs.image_ids))]
    distance = float(np.median(np.linalg.norm(centres, axis=1)))

    def run():
        model, smooth = cal.model, cal.record.smoothness
        if np.isfinite(smooth):
            cov = spline_covariance(model, obs, cal.R, cal.t, smooth)
            u = frames_uncertainty(model, cov, cal.R, cal.t, MAP_STEP_PX, distance)
        else:                    # no correction: the model is its start
            cov = bundle_covariance(model.base, obs, cal.R, cal.t)
            u = frames_uncertainty(model.base, cov, cal.R, cal.t, MAP_STEP_PX, distance)
            u = dataclasses.replace(u, std_px=np.where(np.isfinite(_spline_mask(model, u)), u.std_px, np.nan))
        return {"uncertainty": u, "how": f"at {distance:.3g} target units, fixed to the boards"}

    return run


def _spline_mask(model, u) -> np.ndarray:
    """(H', W') NaN where the spline has no ray at the map's sample pixels."""
    uu, vv = np.meshgrid(u.u, u.v)
    return model.unproject(np.column_stack([uu.ravel(), vv.ravel()]))[1][:, 2].reshape(uu.shape)
