"""Model comparison and selection over one match set.

Every applicable model — parametric (pinhole, fisheye, unified) and generic
(central, axial, non-central) — is fitted to the same observations and measured
the same way (ARCHITECTURE.md → report JSON): RMS, median, p95 and max
reprojection error in pixels, ray–point RMS in target units, and the
leave-images-out cross-validation RMS (BabelCalib's protocol: 5 folds, image i of
the sorted ids in fold i mod 5; train on the other folds, fit only each test
image's pose with the model frozen — LO-RANSAC against its rays — and pool
√(Σ‖e‖²/N) over the test observations; a generic model is scored where at least
``MIN_SUPPORT`` training images saw the pixel, see :func:`cross_validate`).

The recommendation follows the thesis (docs/algorithms.md §5.7): residuals always fall with
a more general model, so selection is by cross-validation. The models are compared on the
test observations that every one of them predicts (``cv_common_rms_px``; a generic
axial or non-central model has no ray where only one training grid was seen, and
skipping those must not count in its favour; each error capped at ``CV_CAP`` × the
pooled median, so that a handful of gross predictions do not decide); among the models whose RMS there is
within ``tolerance`` of the best, the simplest one is recommended (a slightly
non-central camera whose central model predicts as well is central for every
practical purpose, docs/algorithms.md §5.6).

Synopsis::

    cmp = compare_models(matches, image_size=(w, h))
    cmp.rows            # list of report dicts, one per model
    cmp.recommended, cmp.reason
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from scipy.spatial import cKDTree

from core.calib.chain import calibrate_generic
from core.calib.errors import CalibrationError
from core.calib.parametric import PARAMETRIC_MODELS, calibrate_parametric
from core.calib.pose import pose_from_model
from core.errors import RaycalError
from core.jobs import Cancelled, Reporter
from core.matches import MatchSet
from core.models import GenericModel
from core.models.generic import search_project

GENERIC_MODELS = ("generic-central", "generic-axial", "generic-noncentral")
#: All model names, simplest first (the order used to break near-ties).
MODELS = PARAMETRIC_MODELS + GENERIC_MODELS
FOLDS = 5
MIN_SUPPORT = 3   # training images that must have seen a test observation's pixel
CV_CAP = 5.0      # common-observation CV errors are capped at this × their median


def calibrate(matches: MatchSet, model: str, *, image_size=None, exclude=(), robust=None,
              init=None, progress=None, cancel=None):
    """Calibrate ``model`` (a name of :data:`MODELS`) → :class:`core.calib.result.Calibration`.

    robust: robust loss and outlier rejection (None: the model's default — off for
    parametric models, on for generic ones); init: a calibration of the same model on
    more data, to warm-start the refinement (cross-validation folds; a generic model
    then starts from its poses instead of the linear solution and the chaining).
    """
    size = tuple(image_size or matches.image_size or ())
    if model in PARAMETRIC_MODELS:
        return calibrate_parametric(matches, model, image_size=size, exclude=exclude,
                                    robust=bool(robust), init_model=init and init.model,
                                    progress=progress, cancel=cancel)
    if model in GENERIC_MODELS:
        kw = {} if robust is None else {"robust": bool(robust)}
        return calibrate_generic(matches, model.split("-", 1)[1], image_size=size,
                                 exclude=exclude, init=init, progress=progress,
                                 cancel=cancel, **kw)
    raise CalibrationError(f"unknown model {model!r}; choose one of {', '.join(MODELS)}")


# --- posing a test image with a frozen model -----------------------------------------------
def pose_with_frozen_model(model, pixels: np.ndarray, points: np.ndarray,
                           threshold: float | None = None):
    """Pose (R, t) of one test image's target against a calibrated model, model frozen:
    :func:`core.calib.pose.pose_from_model` with the "cauchy" policy — a few poor rays
    (a generic model's rays interpolated across the seam between a rig's cameras, or
    fitted to two points) must not tilt or flip the pose of the whole image; threshold:
    ray–point distance in target units, e.g. 3 × the training fit's ray–point RMS.
    Parametric models are then refined by reprojection. Raises CalibrationError when
    fewer than 6 points have rays.
    """
    return pose_from_model(model, pixels, points, policy="cauchy", threshold=threshold,
                           reproject=model.name in PARAMETRIC_MODELS)


def training_support(matches: MatchSet, train_ids, pixels: np.ndarray) -> np.ndarray:
    """(N,) number of training images with an observation near each pixel (N, 2).

    Near: within 0.75 × that image's median feature spacing — the same pixel for dense
    (per-pixel) matches, anywhere inside the area a grid covers for sparse corners.
    """
    count = np.zeros(len(pixels), int)
    for i in train_ids:
        px = matches[i].active()[0]
        if len(px) < 2:
            continue
        tree = cKDTree(px)
        spacing = float(np.median(tree.query(px, k=2)[0][:, 1]))
        count += tree.query(pixels, k=1)[0] <= 0.75 * spacing
    return count


def project_near(model, points: np.ndarray, near: np.ndarray) -> np.ndarray:
    """(N, 2) projections of model-frame points, each the image nearest to ``near``.

    A rig or a mirror system may image one point at several pixels; the reprojection
    error of an observation is measured to the image found by a local search started at
    the observed pixel (generic models). Where that search leaves the calibrated area,
    a central model (one image per point) falls back to its global search; an axial or
    non-central one has no prediction there (NaN), since its global search may return
    another camera's image of the point.
    """
    if not isinstance(model, GenericModel):
        return model.project(points)
    q = search_project(model.unproject, points, near, tol=model.project_tol)
    miss = ~np.isfinite(q).all(axis=1)
    if miss.any() and model.kind == "central":
        q[miss] = model.project(points[miss])
    return q


def cross_validate(matches: MatchSet, model: str, *, image_size=None, folds: int = FOLDS,
                   init=None, progress=None, cancel=None) -> dict:
    """Leave-images-out cross-validation of ``model``.

    Returns ``{"cv_rms_px", "n_test", "n_unpredicted", "n_unsupported", "failed_folds",
    "errors"}``: the pooled RMS over the test observations the model can predict and,
    for a generic model, the training data support (seen near their pixel by at least
    ``MIN_SUPPORT`` training images, :func:`training_support`: where fewer grids saw a
    pixel, its ray rests on one or two points and the score would measure that instead
    of the model; a parametric model is scored everywhere, and compared with generic
    ones on their common observations, :func:`common_cv_rms`); observations outside a
    generic model's calibrated area (no ray) or of images that could not be posed count
    in ``n_unpredicted``, the others left out in ``n_unsupported`` — reported, not
    silently dropped; ``errors``: image id → (N,)
    error length of each active observation (px), NaN where not scored. Each test image
    is posed by LO-RANSAC at 3 × the training fit's ray–point RMS. ``init``: the
    full-data calibration, used only to warm-start each fold's refinement.
    """
    ids = sorted(im.image_id for im in matches.accepted())
    if len(ids) < folds:
        folds = len(ids)
    rep = Reporter(progress, cancel, total=folds)
    errors, failed, unsupported = {}, [], 0
    for f in range(folds):
        test = [i for j, i in enumerate(ids) if j % folds == f]
        train = [i for i in ids if i not in test]
        for i in test:
            errors[i] = np.full(int(matches[i].active_mask.sum()), np.nan)
        try:
            calib = calibrate(matches, model, image_size=image_size, exclude=set(test),
                              init=init, cancel=cancel)
        except Cancelled:
            raise
        except (RaycalError, np.linalg.LinAlgError) as e:
            failed.append(f"fold {f}: {e}")
            rep.step(f"{model}: fold {f + 1}/{folds} failed")
            continue
        rp = calib.ray_point_rms()
        threshold = 3.0 * rp if np.isfinite(rp) and rp > 0 else None
        for i in test:
            px, X = matches[i].active()
            supported = (training_support(matches, train, px) >= MIN_SUPPORT
                         if model in GENERIC_MODELS else np.ones(len(px), bool))
            unsupported += int((~supported).sum())
            if supported.sum() < 6:
                continue
            try:
                R, t = pose_with_frozen_model(calib.model, px[supported], X[supported],
                                              threshold)
            except (RaycalError, np.linalg.LinAlgError):
                continue
            e = np.linalg.norm(project_near(calib.model, X @ R.T + t, px) - px, axis=1)
            errors[i] = np.where(supported, e, np.nan)
        rep.step(f"{model}: fold {f + 1}/{folds}")
    e = np.concatenate(list(errors.values())) if errors else np.zeros(0)
    good = np.isfinite(e)
    return {"cv_rms_px": float(np.sqrt(np.mean(e[good] ** 2))) if good.any() else float("nan"),
            "n_test": int(good.sum()), "n_unpredicted": int((~good).sum()) - unsupported,
            "n_unsupported": unsupported, "failed_folds": failed, "errors": errors}


def common_cv_rms(cvs: dict) -> dict:
    """Cross-validation RMS of each model over the test observations that *every* model
    predicts: name → px (NaN when they share none). cvs: name → :func:`cross_validate`
    result. Models are compared on the same observations: a generic model without a ray
    at a pixel seen by a single training grid is not credited with skipping it.

    Each error is capped at ``CV_CAP`` × the median error over those observations (all
    models pooled; ≈ 6 σ for Gaussian noise): a handful of gross predictions — an edge
    pixel whose ray rests on three close points, a mismatched test point — would
    otherwise decide between models that agree everywhere else, and still count as
    the cap.
    """
    if not cvs:
        return {}
    ids = next(iter(cvs.values()))["errors"].keys()
    mask = {i: np.logical_and.reduce([np.isfinite(c["errors"][i]) for c in cvs.values()])
            for i in ids}
    errs = {name: np.concatenate([c["errors"][i][mask[i]] for i in ids]) if ids else np.zeros(0)
            for name, c in cvs.items()}
    pooled = np.concatenate(list(errs.values()))
    if not len(pooled):
        return {name: float("nan") for name in cvs}
    cap = CV_CAP * float(np.median(pooled))
    return {name: float(np.sqrt(np.mean(np.minimum(e, cap) ** 2))) for name, e in errs.items()}


# --- reports ---------------------------------------------------------------------------------
def n_params(calib) -> int:
    """Number of free parameters of a calibration: model parameters + 6 per free pose."""
    model = calib.model
    k = len(calib.image_ids)
    if hasattr(model, "params") and model.name in PARAMETRIC_MODELS:
        return len(model.params()) + 6 * k
    per_ray = {"central": 2, "axial": 3, "noncentral": 4}[model.kind]
    gauge = {"central": 3, "axial": 4, "noncentral": 0}[model.kind]
    return per_ray * len(model.pixels) + gauge + 6 * (k - 1)


def model_report(name: str, calib, cv: dict | None = None) -> dict:
    """The report dict of ARCHITECTURE.md for one calibrated model."""
    model = calib.model
    params = (dict(zip(model.param_names, map(float, model.params())))
              if name in PARAMETRIC_MODELS else
              {"n_rays": int(len(model.pixels)), "kind": model.kind})
    rep = {"model": name, **calib.summary()}
    rep.update(cv_rms_px=float("nan") if cv is None else cv["cv_rms_px"],
               n_params=n_params(calib), params=params, warnings=list(calib.warnings))
    if cv is not None:
        rep["cv_unpredicted"] = cv["n_unpredicted"]
        rep["cv_unsupported"] = cv["n_unsupported"]
        rep["warnings"] += cv["failed_folds"]
        if cv["n_unpredicted"]:
            rep["warnings"].append(f"cross-validation: {cv['n_unpredicted']} test observations "
                                   "had no prediction (outside the calibrated area)")
    return rep


@dataclass
class Comparison:
    """rows: report dicts in :data:`MODELS` order; calibrations: name → Calibration;
    failed: name → one-line reason; recommended / reason: the selection."""

    rows: list[dict]
    calibrations: dict
    failed: dict = field(default_factory=dict)
    recommended: str | None = None
    reason: str = ""

    def to_dict(self) -> dict:
        return {"models": self.rows, "failed": self.failed,
                "recommended": self.recommended, "reason": self.reason}


def recommend(rows: list[dict], tolerance: float = 0.05) -> tuple[str | None, str]:
    """Simplest model whose cross-validation RMS is within ``tolerance`` of the best.

    The RMS compared is ``cv_common_rms_px`` (every model on the same test observations)
    when every row has it, else ``cv_rms_px``. Models that could not be cross-validated
    but fit at under half the recommended one's RMS are named in the reason.
    """
    scored = [r for r in rows if np.isfinite(r["cv_rms_px"])]
    if not scored:
        return None, "no model could be cross-validated"
    key = "cv_common_rms_px" if all(np.isfinite(r.get("cv_common_rms_px", np.nan))
                                    for r in scored) else "cv_rms_px"
    on = " on the test observations every model predicts" if key != "cv_rms_px" else ""
    best = min(scored, key=lambda r: r[key])
    near = [r for r in scored if r[key] <= best[key] * (1 + tolerance)]
    pick = min(near, key=lambda r: (MODELS.index(r["model"]), r[key]))
    if pick is best:
        reason = (f"lowest cross-validation RMS{on} ({best[key]:.3f} px) and no simpler "
                  f"model within {tolerance:.0%} of it")
    else:
        simpler = (f"fewer parameters ({pick['n_params']} vs {best['n_params']})"
                   if pick["n_params"] < best["n_params"] else "a simpler model")
        reason = (f"cross-validation RMS{on} {pick[key]:.3f} px, within {tolerance:.0%} of "
                  f"the best ({best['model']}, {best[key]:.3f} px) with {simpler}: "
                  "the extra generality only fits noise")
    better = [r for r in rows if not np.isfinite(r["cv_rms_px"])
              and r.get("rms_px", np.inf) < 0.5 * pick.get("rms_px", np.inf)]
    if better:
        reason += ("; not cross-validated (too few grids see their pixels — add overlapping "
                   "grids to test them): " + ", ".join(
                       f"{r['model']} (RMS {r['rms_px']:.3g} px)" for r in better))
    return pick["model"], reason


def applicable_models(matches: MatchSet) -> tuple[str, ...]:
    """Models worth fitting: generic models need at least 3 accepted images."""
    n = len(matches.accepted())
    return tuple(m for m in MODELS if m in PARAMETRIC_MODELS or n >= 3)


def compare_models(matches: MatchSet, models=None, *, image_size=None, cv: bool = True,
                   tolerance: float = 0.05, progress=None, cancel=None) -> Comparison:
    """Fit and cross-validate every model of ``models`` (default: all applicable)."""
    models = tuple(models or applicable_models(matches))
    rep = Reporter(progress, cancel, total=len(models) * (1 + (FOLDS if cv else 0)))
    rows, calibs, failed, cvs = [], {}, {}, {}
    for name in models:
        t0 = time.perf_counter()
        try:
            calib = calibrate(matches, name, image_size=image_size, cancel=cancel)
        except Cancelled:
            raise
        except (RaycalError, np.linalg.LinAlgError) as e:
            failed[name] = str(e).splitlines()[0] if str(e) else type(e).__name__
            rep.step(f"{name} failed", n=1 + (FOLDS if cv else 0))
            continue
        rep.step(f"{name} calibrated in {time.perf_counter() - t0:.1f} s")
        cvres = None
        if cv:
            def fold_progress(done, total, msg, _base=rep.done):
                if rep.progress:
                    rep.progress(_base + done, rep.total, msg)
            cvres = cross_validate(matches, name, image_size=image_size, init=calib,
                                   progress=fold_progress, cancel=cancel)
            rep.done += FOLDS
        rows.append(model_report(name, calib, cvres))
        calibs[name] = calib
        if cvres is not None:
            cvs[name] = cvres
    common = common_cv_rms(cvs)
    for r in rows:
        if r["model"] in common:
            r["cv_common_rms_px"] = common[r["model"]]
    rec, reason = recommend(rows, tolerance) if cv else (None, "cross-validation not run")
    return Comparison(rows, calibs, failed, rec, reason)
