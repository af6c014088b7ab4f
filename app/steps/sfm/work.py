"""The work of structure from motion shared by the step and ``raycal sfm`` (no Qt, no CLI):
cameras from files, matching every pair of images, the poses and report documents.

    model, what = load_camera("S.raycal")          # or a model JSON / YAML / cameras.txt
    m, motion = match_pair(img1, img2, model1, model2)   # SIFT, then the epipolar filter
    pairs = match_all(images, models, ratio=0.75, threshold=2.0, seed=0)
    poses = poses_dict(rec, models); report = sfm_report(rec, models, tracks, pairs)
"""
from __future__ import annotations

from pathlib import Path

from app.steps.sfm.figures import reprojection_rms
from core.errors import RaycalError
from core.sfm.matching import THRESHOLD_PX, filter_matches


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


def match_pair(image1, image2, model1, model2, *, views=(0, 1), ratio: float = 0.75,
               n_features: int = 4000, threshold_px: float = THRESHOLD_PX, seed: int = 0,
               cancel=None):
    """(PairMatches, RelativeMotion) of two images (H, W) grey or (H, W, 3) uint8 taken by
    ``model1`` and ``model2``: SIFT matches (ratio test both ways, mutual best), then
    :func:`core.sfm.matching.filter_matches`. MatchingError when SIFT finds no match."""
    from core.epipolar.matching import match_sift
    pairs = match_sift(image1, image2, ratio=ratio, n_features=n_features, cancel=cancel)
    return filter_matches(model1, model2, pairs[:, :2], pairs[:, 2:], views=views,
                          threshold_px=threshold_px, seed=seed)


def match_all(images, models, ratio, threshold, seed, progress=None, cancel=None):
    """PairMatches of every pair of images (i < j): SIFT, then the epipolar filter. A pair
    that cannot be matched is left out; SfmError (naming why) when none can."""
    from core.epipolar.matching import MatchingError
    from core.jobs import Reporter
    from core.sfm.errors import SfmError

    todo = [(i, j) for i in range(len(images)) for j in range(i + 1, len(images))]
    rep = Reporter(progress, cancel, total=len(todo))
    pairs, why = [], []
    for i, j in todo:
        try:
            m, _ = match_pair(images[i], images[j], models[i], models[j], views=(i, j),
                              ratio=ratio, threshold_px=threshold, seed=seed, cancel=cancel)
            pairs.append(m)
        except (MatchingError, SfmError) as e:
            why.append(f"images {i} and {j}: {str(e).splitlines()[0]}")
        rep.step(f"images {i} and {j}")
    if not pairs:
        raise SfmError("no pair of images could be matched (" + "; ".join(why) + ")")
    return pairs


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
