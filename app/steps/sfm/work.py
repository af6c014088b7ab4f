"""The work of structure from motion shared by the step and ``raycal sfm`` (no Qt, no CLI):
cameras from files, the poses and report documents (the matching is
:func:`core.sfm.matching.match_all`).

    model, what = load_camera("S.raycal")          # or a model JSON / YAML / cameras.txt
    poses = poses_dict(rec, models); report = sfm_report(rec, models, tracks, pairs)
"""
from __future__ import annotations

from pathlib import Path

from app.steps.sfm.figures import reprojection_rms
from core.errors import RaycalError


class CameraFileError(RaycalError):
    """A camera file that cannot be used: missing, malformed, or a session without a model."""


def load_camera(path) -> tuple[object, str]:
    """(CameraModel, "name: what") of a session folder (its model in use, or its only
    calibration) or a model file; CameraFileError with the reason otherwise."""
    from core.calib.result import Calibration
    from core.io.model_io import load_model
    from core.io.session import SESSION_FILE, load_session

    p = Path(path)
    if p.is_dir() or p.name == SESSION_FILE:
        folder = p.parent if p.name == SESSION_FILE else p
        session = load_session(folder)
        cals = session.calibrations
        name = session.chosen if session.chosen in cals else (next(iter(cals)) if len(cals) == 1
                                                               else None)
        if name is None:
            why = "no calibration" if not cals else "several calibrations and none in use"
            raise CameraFileError(f"session {folder} has {why}")
        try:
            return Calibration.from_dict(cals[name]).model, f"{folder.name}: {name}"
        except (RaycalError, KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
            raise CameraFileError(f"calibration {name!r} of {folder} cannot be read: {e}") from None
    model = load_model(p)
    return model, f"{p.name}: {model.name}"


def poses_dict(rec, models) -> dict:
    """The poses file: per view, R (3, 3) and t (3,) view → world, or null when not posed."""
    return {"frame": "view 0's model frame; X_world = R X_view + t",
            "scale_known": bool(rec.scale_known),
            "views": [{"view": v, "model": m.name, "kind": m.kind,
                       "registered": bool(rec.registered[v]),
                       "R": rec.R[v].tolist() if rec.registered[v] else None,
                       "t": rec.t[v].tolist() if rec.registered[v] else None}
                      for v, m in enumerate(models)]}


def sfm_report(rec, models, tracks, pairs) -> dict:
    """report.json: the reconstruction's report() plus the matches per pair and the
    re-projection RMS (px) of the final points over the used observations."""
    r = rec.report()
    r["matches"] = [{"views": list(m.views), **m.counts()} for m in pairs]
    r["reprojection_rms_px"] = reprojection_rms(rec, models, tracks)
    return r
