"""Model comparison and selection over one match set.

Every applicable model — parametric (pinhole, fisheye, unified), the smooth central
generic model (spline-central, :mod:`core.calib.spline`) and the per-pixel generic ones
(central, axial, non-central) — is fitted to the same observations and measured
the same way (ARCHITECTURE.md → report JSON): RMS, median, p95 and max
reprojection error in pixels, ray–point RMS in target units, and the
leave-images-out cross-validation RMS (BabelCalib's protocol: 5 folds, image i of
the sorted ids in fold i mod 5; calibrate on the other folds alone, from their own
start; fit only each test image's pose with the model frozen — LO-RANSAC against its
rays — and pool √(Σ‖e‖²/N) over every test observation, none rejected).

An observation the model cannot predict (outside a generic model's calibrated area, an
image that could not be posed, every observation of a fold that failed) counts at the
stated penalty ``CV_CAP`` × the median predicted error (``cv_penalty_px``); the report
gives per model ``cv_coverage`` (fraction of the test observations predicted) and
``cv_failed_folds``.

The recommendation follows the thesis (docs/algorithms.md §5.7): residuals always fall with
a more general model, so selection is by cross-validation. A model with a failed fold or
a coverage under ``MIN_COVERAGE`` is never recommended (:func:`ineligible`, the reason
says so); among the others, the simplest whose ``cv_rms_px`` is within ``tolerance`` of
the best is recommended (a slightly non-central camera whose central model predicts as
well is central for every practical purpose, docs/algorithms.md §5.6). A secondary
figure, ``cv_common_capped_rms_px`` (the RMS over the test observations every model
predicts, each error capped, :func:`common_cv_rms`), is reported for diagnosis only.

Synopsis::

    cmp = compare_models(matches, image_size=(w, h))
    cmp.rows            # list of report dicts, one per model
    cmp.recommended, cmp.reason, cmp.ineligible
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np


from core.calib.errors import CalibrationError
from core.calib.names import (GENERIC_MODELS, MODELS, PARAMETRIC_MODELS, SMOOTH_LINE_MODELS,
                              SMOOTH_MODELS)
from core.calib.parametric import calibrate_parametric
from core.calib.pose import pose_from_model
from core.errors import RaycalError
from core.matches import MatchSet

FOLDS = 5
MIN_SUPPORT = 3   # training images that must have seen a test observation's pixel
CV_CAP = 5.0      # a test observation without a prediction counts as this × the median error
MIN_COVERAGE = 0.99   # a model predicting fewer of the test observations is not recommended
OVERFIT_RATIO = 2.0   # CV RMS above this × the training RMS: the "overfits" warning


def calibrate(matches: MatchSet, model: str, *, image_size=None, exclude=(), robust=None,
              init=None, progress=None, cancel=None):
    """Calibrate ``model`` (a name of :data:`MODELS`) → :class:`core.calib.result.Calibration`.

    robust: robust loss and outlier rejection (None: the model's default — off for
    parametric models, on for generic ones); init: a calibration of the same model to
    warm-start the refinement (a generic model then starts from its poses instead of the
    linear solution and the chaining). Cross-validation folds never pass one: a fit
    that saw the held-out images would leak them into the fold. The smooth model takes
    neither (it starts from its own parametric fit and chooses its knots on the images
    it is given).
    """
    size = tuple(image_size or matches.image_size or ())
    if model in PARAMETRIC_MODELS:
        return calibrate_parametric(matches, model, image_size=size, exclude=exclude,
                                    robust=bool(robust), init_model=init and init.model,
                                    progress=progress, cancel=cancel)
    if model in SMOOTH_MODELS:
        from core.calib.spline import calibrate_spline     # scipy's sparse solver, on demand

        return calibrate_spline(matches, image_size=size, exclude=exclude, progress=progress,
                                cancel=cancel)
    if model in SMOOTH_LINE_MODELS:
        from core.calib.spline_axial import calibrate_spline_lines   # on demand

        return calibrate_spline_lines(matches, model.split("-", 1)[1], image_size=size,
                                      exclude=exclude, progress=progress, cancel=cancel)
    if model in GENERIC_MODELS:
        from core.calib.chain import calibrate_generic     # the generic pipeline, on demand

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
                           reproject=model.name in PARAMETRIC_MODELS + SMOOTH_MODELS
                           + SMOOTH_LINE_MODELS)


def training_support(matches: MatchSet, train_ids, pixels: np.ndarray) -> np.ndarray:
    """(N,) number of training images with an observation near each pixel (N, 2).

    Near: within 0.75 × that image's median feature spacing — the same pixel for dense
    (per-pixel) matches, anywhere inside the area a grid covers for sparse corners.
    """
    from scipy.spatial import cKDTree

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
    if model.name != "generic":
        return model.project_observed(points, near)
    from core.models.generic import search_project

    q = search_project(model.unproject, points, near, tol=model.project_tol)
    miss = ~np.isfinite(q).all(axis=1)
    if miss.any() and model.kind == "central":
        q[miss] = model.project(points[miss])
    return q


def fold_errors(matches: MatchSet, model: str, calib, train, image_id) -> tuple[np.ndarray, int]:
    """((N,) error length (px) of each active observation of held-out image ``image_id``
    under the fold's calibration ``calib``, NaN where the model has no prediction; the
    number of those observations a generic model's training images support too thinly).

    The pose is fitted with the model frozen (:func:`pose_with_frozen_model`, LO-RANSAC
    at 3 × the training fit's ray–point RMS) to the observations whose pixel at least
    ``MIN_SUPPORT`` training images saw (generic models; all of them when fewer than 6
    are); every observation is then scored. All NaN when the image cannot be posed or
    the model cannot project (a per-pixel central model fitted to a rig may fold its
    directions so that no inverse exists).
    """
    px, X = matches[image_id].active()
    e = np.full(len(px), np.nan)
    rp = calib.ray_point_rms()
    threshold = 3.0 * rp if np.isfinite(rp) and rp > 0 else None
    use = (training_support(matches, train, px) >= MIN_SUPPORT
           if model in GENERIC_MODELS else np.ones(len(px), bool))
    thin = int((~use).sum())
    if use.sum() < 6:
        use = np.ones(len(px), bool)
    try:
        R, t = pose_with_frozen_model(calib.model, px[use], X[use], threshold)
        q = project_near(calib.model, X @ R.T + t, px)
    except (RaycalError, np.linalg.LinAlgError):    # no pose, or a model that cannot project
        return e, thin
    ok = np.isfinite(q).all(axis=1)
    e[ok] = np.linalg.norm(q[ok] - px[ok], axis=1)
    return e, thin


def cv_score(errors: dict) -> dict:
    """The protocol's figures from ``errors`` (image id → (N,) error px, NaN = no
    prediction): ``cv_rms_px`` = √(Σ e² / N) over *every* test observation, none
    rejected, each one without a prediction (outside the calibrated area, an image that
    could not be posed, a failed fold) counted at ``cv_penalty_px`` = ``CV_CAP`` × the
    median of the predicted errors; ``cv_coverage``: fraction predicted; NaN RMS when
    none is."""
    e = np.concatenate([np.asarray(v, float) for v in errors.values()]) if errors else np.zeros(0)
    good = np.isfinite(e)
    if not good.any():
        return {"cv_rms_px": float("nan"), "cv_coverage": 0.0, "cv_penalty_px": float("nan"),
                "n_test": int(len(e)), "n_unpredicted": int(len(e))}
    penalty = CV_CAP * float(np.median(e[good]))
    scored = np.where(good, e, penalty)
    return {"cv_rms_px": float(np.sqrt(np.mean(scored ** 2))),
            "cv_coverage": float(good.mean()), "cv_penalty_px": penalty,
            "n_test": int(len(e)), "n_unpredicted": int((~good).sum())}


def fold_split(ids, folds: int, f: int) -> tuple[list, list]:
    """(test ids, training ids) of fold ``f``: image i of the sorted ``ids`` in fold i mod
    ``folds``."""
    test = [i for j, i in enumerate(ids) if j % folds == f]
    return test, [i for i in ids if i not in test]


def _first_line(e: BaseException) -> str:
    return str(e).splitlines()[0] if str(e) else type(e).__name__


def _fit_job(matches, model, image_size, cancel) -> dict:
    """The fit of ``model`` on every image → {"calib": Calibration | None, "failed":
    one-line reason | None, "calib_s": CPU seconds of this thread (BLAS runs in it)}."""
    t0 = time.thread_time()
    try:
        calib, why = calibrate(matches, model, image_size=image_size, cancel=cancel), None
    except (RaycalError, np.linalg.LinAlgError) as e:
        calib, why = None, _first_line(e)
    return {"calib": calib, "failed": why, "calib_s": time.thread_time() - t0}


def _fold_job(matches, model, image_size, f, folds, cancel) -> dict:
    """Fold ``f`` of ``folds``: calibrated from its training images alone, each held-out
    image then scored (:func:`fold_errors`) → {"errors": image id → (N,) px (all NaN
    when the fold failed), "unsupported": count, "failed": line | None, "calib_s",
    "test_s": CPU seconds of this thread}."""
    test, train = fold_split(sorted(im.image_id for im in matches.accepted()), folds, f)
    errors = {i: np.full(int(matches[i].active_mask.sum()), np.nan) for i in test}
    out = {"errors": errors, "unsupported": 0, "failed": None, "test_s": 0.0}
    t0 = time.thread_time()
    try:
        calib = calibrate(matches, model, image_size=image_size, exclude=tuple(test),
                          cancel=cancel)
    except (RaycalError, np.linalg.LinAlgError) as e:
        out.update(failed=f"cross-validation fold {f + 1} of {folds} failed: {_first_line(e)}",
                   calib_s=time.thread_time() - t0)
        return out
    t1 = time.thread_time()
    for i in test:
        errors[i], thin = fold_errors(matches, model, calib, train, i)
        out["unsupported"] += thin
    out.update(calib_s=t1 - t0, test_s=time.thread_time() - t1)
    return out


def _job(job: tuple, cancel=None) -> dict:
    """One work item of a comparison, run by :func:`core.pool.run_jobs` (in a worker
    process or here): ("fit", matches, model, image_size) or ("fold", matches, model,
    image_size, f, folds)."""
    if job[0] == "fit":
        return _fit_job(*job[1:], cancel)
    return _fold_job(*job[1:], cancel)


def _describe(job: tuple, res: dict) -> str:
    model = job[2]
    if job[0] == "fit":
        return (f"{model} failed" if res["failed"] else
                f"{model} calibrated in {res['calib_s']:.1f} s")
    return f"{model}: fold {job[4] + 1}/{job[5]}" + (" failed" if res["failed"] else "")


def _cv_summary(fold_results: list[dict]) -> dict:
    """:func:`cross_validate`'s result from the folds' :func:`_fold_job` results."""
    errors = {i: e for r in fold_results for i, e in r["errors"].items()}
    failed = [r["failed"] for r in fold_results if r["failed"]]
    return {**cv_score(errors), "n_unsupported": sum(r["unsupported"] for r in fold_results),
            "failed_folds": failed, "errors": dict(sorted(errors.items())),
            "fold_times_s": [(r["calib_s"], r["test_s"]) for r in fold_results]}


def _fold_jobs(matches, model, image_size, folds) -> list[tuple]:
    folds = min(folds, len(matches.accepted()))
    return [("fold", matches, model, image_size, f, folds) for f in range(folds)]


def cross_validate(matches: MatchSet, model: str, *, image_size=None, folds: int = FOLDS,
                   progress=None, cancel=None, workers: int | None = None) -> dict:
    """Leave-images-out cross-validation of ``model`` (ARCHITECTURE.md's protocol).

    Each fold is calibrated from its training images alone, from its own start (nothing
    computed with the held-out images reaches it); each held-out image is then posed with
    the model frozen and every one of its observations scored (:func:`fold_errors`).
    The folds run in ``workers`` processes (:func:`core.pool.run_jobs`; the figures do
    not depend on their number).
    Returns :func:`cv_score`'s figures and ``"failed_folds"`` (one line per fold that
    could not be calibrated: its test observations count as unpredicted),
    ``"n_unsupported"`` (test observations of a generic model whose pixel fewer than
    ``MIN_SUPPORT`` training images saw: scored, but left out of the pose fit),
    ``"errors"`` (image id → (N,) error px of each active observation, NaN where none)
    and ``"fold_times_s"`` (per fold: calibration and test-pose CPU seconds).
    """
    from core.pool import run_jobs                   # multiprocessing: on demand

    jobs = _fold_jobs(matches, model, image_size, folds)
    res = run_jobs(_job, jobs, workers=workers, progress=progress, cancel=cancel,
                   describe=_describe)
    return _cv_summary(res)


def common_cv_rms(cvs: dict) -> dict:
    """The secondary, diagnostic figure ``cv_common_capped_rms_px``: each model's RMS
    over the test observations that *every* model predicts, each error capped at
    ``CV_CAP`` × their pooled median (all models; ≈ 6 σ for Gaussian noise): name → px
    (NaN when they share none). cvs: name → :func:`cross_validate` result. It shows how
    the models compare where all of them predict and without a few gross errors; it is
    not the protocol's figure and never decides the recommendation alone.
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
    if model.name in SMOOTH_MODELS:
        return int(model.coeffs.size + model.radial.size) + 6 * k
    if model.name in SMOOTH_LINE_MODELS:        # fields, the axis' two angles, poses
        return int(model.dcoeffs.size + model.ocoeffs.size) + 2 * (model.kind == "axial") + 6 * k
    per_ray = {"central": 2, "axial": 3, "noncentral": 4}[model.kind]
    gauge = {"central": 3, "axial": 4, "noncentral": 0}[model.kind]
    return per_ray * len(model.pixels) + gauge + 6 * (k - 1)


def overfit_warning(rms_px: float, cv_rms_px: float) -> str | None:
    """The warning when the held-out error exceeds ``OVERFIT_RATIO`` × the training one."""
    if np.isfinite(rms_px) and np.isfinite(cv_rms_px) and cv_rms_px > OVERFIT_RATIO * rms_px:
        return (f"overfits: more data or a coarser model (cross-validation RMS "
                f"{cv_rms_px:.3g} px is over {OVERFIT_RATIO:g} × the training RMS "
                f"{rms_px:.3g} px)")
    return None


def model_report(name: str, calib, cv: dict | None = None) -> dict:
    """The report dict of ARCHITECTURE.md for one calibrated model; with a
    cross-validation also ``cv_coverage``, ``cv_failed_folds``, ``cv_penalty_px``,
    ``cv_unpredicted`` and ``cv_unsupported`` (see :func:`cross_validate`)."""
    model = calib.model
    if name in PARAMETRIC_MODELS:
        params = dict(zip(model.param_names, map(float, model.params())))
    elif name in SMOOTH_MODELS + SMOOTH_LINE_MODELS:
        params = {"knots": list(model.knots), "kind": model.kind,
                  "knot_cv_curve": calib.info.get("cv_curve", {}),
                  "smoothness": calib.info.get("smoothness"),
                  "start": calib.info.get("spline_start")}
        if model.kind == "axial":
            params["axis"] = list(model.axis)
    else:
        params = {"n_rays": int(len(model.pixels)), "kind": model.kind}
    rep = {"model": name, **calib.summary()}
    rep.update(cv_rms_px=float("nan") if cv is None else cv["cv_rms_px"],
               n_params=n_params(calib), params=params, warnings=list(calib.warnings))
    if cv is None:
        return rep
    rep.update(cv_coverage=cv["cv_coverage"], cv_failed_folds=len(cv["failed_folds"]),
               cv_penalty_px=cv["cv_penalty_px"], cv_unpredicted=cv["n_unpredicted"],
               cv_unsupported=cv["n_unsupported"])
    rep["warnings"] += cv["failed_folds"]
    if cv["n_unpredicted"]:
        rep["warnings"].append(
            f"cross-validation: {cv['n_unpredicted']} of {cv['n_test']} test observations had "
            f"no prediction (outside the calibrated area, an image that could not be posed or "
            f"a failed fold); each counts as {cv['cv_penalty_px']:.3g} px in the CV RMS")
    over = overfit_warning(rep.get("rms_px", np.nan), cv["cv_rms_px"])
    if over:
        rep["warnings"].append(over)
    return rep


@dataclass
class Comparison:
    """rows: report dicts in :data:`MODELS` order; calibrations: name → Calibration;
    failed: name → one-line reason; recommended / reason: the selection; ineligible:
    name → why a cross-validated model may not be recommended (:func:`ineligible`);
    timings: name → seconds of its fit and of each fold (:func:`compare_models`)."""

    rows: list[dict]
    calibrations: dict
    failed: dict = field(default_factory=dict)
    recommended: str | None = None
    reason: str = ""
    ineligible: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"models": self.rows, "failed": self.failed, "recommended": self.recommended,
                "reason": self.reason, "ineligible": self.ineligible}


def ineligible(row: dict) -> str | None:
    """Why a report row may not be recommended, or None: it was not cross-validated, a
    fold failed, or it predicts under ``MIN_COVERAGE`` of the test observations."""
    if not np.isfinite(row.get("cv_rms_px", np.nan)):
        return "not cross-validated"
    failed = row.get("cv_failed_folds")
    if failed is None or failed > 0:
        return (f"{failed} of {FOLDS} cross-validation folds failed" if failed
                else "no cross-validation fold count")
    cover = row.get("cv_coverage")
    if cover is None or not cover >= MIN_COVERAGE:
        return (f"predicts only {100 * cover:.1f} % of the test observations (needs "
                f"{100 * MIN_COVERAGE:g} %)" if cover is not None else "no coverage figure")
    return None


def recommend(rows: list[dict], tolerance: float = 0.05) -> tuple[str | None, str]:
    """Simplest eligible model whose ``cv_rms_px`` (the protocol's figure, every test
    observation) is within ``tolerance`` of the best eligible one's.

    A model is eligible unless :func:`ineligible` says otherwise; the reason names the
    cross-validated models left out and why, and the models that could not be
    cross-validated but fit at under half the recommended one's RMS.
    """
    why = {r["model"]: ineligible(r) for r in rows}
    scored = [r for r in rows if why[r["model"]] is None]
    left_out = "; ".join(f"{r['model']} {why[r['model']]}" for r in rows
                         if why[r["model"]] and np.isfinite(r.get("cv_rms_px", np.nan)))
    if not scored:
        return None, ("no model is recommended: " + (left_out or "no model could be "
                                                     "cross-validated"))
    best = min(scored, key=lambda r: r["cv_rms_px"])
    near = [r for r in scored if r["cv_rms_px"] <= best["cv_rms_px"] * (1 + tolerance)]
    pick = min(near, key=lambda r: (MODELS.index(r["model"]), r["cv_rms_px"]))
    if pick is best:
        reason = (f"lowest cross-validation RMS ({best['cv_rms_px']:.3f} px) and no simpler "
                  f"model within {tolerance:.0%} of it")
    else:
        simpler = (f"fewer parameters ({pick['n_params']} vs {best['n_params']})"
                   if pick["n_params"] < best["n_params"] else "a simpler model")
        reason = (f"cross-validation RMS {pick['cv_rms_px']:.3f} px, within {tolerance:.0%} "
                  f"of the best ({best['model']}, {best['cv_rms_px']:.3f} px) with {simpler}: "
                  "the extra generality only fits noise")
    if left_out:
        reason += f"; not eligible: {left_out}"
    better = [r for r in rows if not np.isfinite(r["cv_rms_px"])
              and r.get("rms_px", np.inf) < 0.5 * pick.get("rms_px", np.inf)]
    if better:
        reason += ("; not cross-validated (too few grids see their pixels — add overlapping "
                   "grids to test them): " + ", ".join(
                       f"{r['model']} (RMS {r['rms_px']:.3g} px)" for r in better))
    return pick["model"], reason


def applicable_models(matches: MatchSet) -> tuple[str, ...]:
    """Models worth fitting: generic models need at least 3 accepted images. The smooth
    line models are fitted only when named: on the simulator they do not yet reach their
    goals (docs/algorithms.md §11.1), and each costs minutes per comparison."""
    n = len(matches.accepted())
    return tuple(m for m in MODELS if m in PARAMETRIC_MODELS
                 or (n >= 3 and m not in SMOOTH_LINE_MODELS))


#: Submission order of the work items, slowest models first so that the cores end together
#: (the smooth models, not listed, go first); per item, benchmarks/compare_speed.py: an
#: axial item costs about twice a non-central one, which costs twice a central one.
COST_ORDER = ("generic-axial", "generic-noncentral", "generic-central") + PARAMETRIC_MODELS[::-1]


def compare_models(matches: MatchSet, models=None, *, image_size=None, cv: bool = True,
                   tolerance: float = 0.05, progress=None, cancel=None,
                   workers: int | None = None) -> Comparison:
    """Fit and cross-validate every model of ``models`` (default: all applicable); the
    folds calibrate from their training images alone (:func:`cross_validate`).

    Every (model, fit on all images | fold) pair is one work item, run in ``workers``
    processes (default: all cores; 1: in this process) by :func:`core.pool.run_jobs`;
    the result does not depend on their number. A model whose fit on all images fails
    is reported in ``failed`` and its folds are dropped. ``timings``: name →
    {"fit_s": CPU seconds, "folds_s": [(calibration, test-pose CPU s) per fold]} (CPU
    time: the cost of an item, whatever else the machine runs).
    """
    from core.pool import run_jobs                   # multiprocessing: on demand

    models = tuple(models or applicable_models(matches))
    jobs = []
    for name in sorted(models, key=lambda m: COST_ORDER.index(m) if m in COST_ORDER else -1):
        jobs.append(("fit", matches, name, image_size))
        jobs += _fold_jobs(matches, name, image_size, FOLDS) if cv else []
    res = run_jobs(_job, jobs, workers=workers, progress=progress, cancel=cancel,
                   describe=_describe)
    fits = {j[2]: r for j, r in zip(jobs, res) if j[0] == "fit"}
    folds = {name: [r for j, r in zip(jobs, res) if j[0] == "fold" and j[2] == name]
             for name in models}
    rows, calibs, failed, cvs, timings = [], {}, {}, {}, {}
    for name in models:
        if fits[name]["failed"]:
            failed[name] = fits[name]["failed"]
            continue
        cvres = _cv_summary(folds[name]) if cv else None
        if cv:
            cvs[name] = cvres
        timings[name] = {"fit_s": fits[name]["calib_s"],
                         "folds_s": cvres["fold_times_s"] if cv else []}
        calibs[name] = fits[name]["calib"]
        rows.append(model_report(name, calibs[name], cvres))
    common = common_cv_rms(cvs)
    for r in rows:
        if r["model"] in common:
            r["cv_common_capped_rms_px"] = common[r["model"]]
    if not cv:
        return Comparison(rows, calibs, failed, None, "cross-validation not run",
                          timings=timings)
    rec, reason = recommend(rows, tolerance)
    out = {r["model"]: ineligible(r) for r in rows}
    return Comparison(rows, calibs, failed, rec, reason, {k: v for k, v in out.items() if v},
                      timings)
