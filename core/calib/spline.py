"""Calibration of the smooth central generic model (:class:`core.models.SplineModel`).

Pipeline (docs/algorithms.md, "Smooth generic models"):

1. start: the parametric models of ``STARTS`` fitted by reprojection bundle adjustment
   (:func:`core.calib.parametric.fit_parametric`); when the knots or the smoothness are
   searched, the one that predicts the inner folds' held-out images best is kept
   (:func:`pick_start`), else the one with the lowest RMS (the thesis's linear pipeline
   is not used: it cannot start on several real sets);
2. the spline: the start as its base, zero correction; its coordinates' ξ fitted to
   the start's rays (:func:`fit_base`); a domain covering the start's rays of the
   image and of every observation out to 1.1 × the widest observed angle (5 % margin),
   and a radial profile over the observations' radii with as many control points as
   across x (:func:`spline_from_model`, :func:`radial_knots`: a mirror's rotationally
   symmetric residual ripple, which the 2-D grid follows only with fine knots both ways);
3. the knot count across x (ny follows from the domain's aspect) and the curvature
   weight, unless given: the simplest candidate whose ``INNER_FOLDS``-fold
   leave-images-out RMS on the training images is within ``KNOT_TOLERANCE`` of the best
   (:func:`cv_grid`), among ``KNOT_CHOICES`` × ``SMOOTHNESS_CHOICES`` and "no
   correction" (the parametric start itself: when the data support no correction the
   model predicts as its start does); a correction competes only when it beats "no
   correction" on the held-out images beyond their scatter (:func:`significant`). The
   folds are the outer comparison's (image i in fold i mod 3); in each, the start is
   refitted on the fold's training images alone, the spline refined on them, and each
   held-out image posed with the model frozen and scored on every active corner as the
   comparison does; the curve (best RMS per knot count, 0 = no correction) is kept in
   the record;
4. the bundle adjustment of :mod:`core.calib.spline_bundle` on every image (none for
   "no correction": the spline's control points stay zero, a warning says so).

Synopsis::

    calib = calibrate_spline(matches, image_size=(w, h))        # knots=None: by CV
    calib.model, calib.record.cv_curve, calib.record.knots
"""
from __future__ import annotations

import time

import numpy as np

from core.calib.errors import CalibrationError
from core.calib.parametric import (Observations, _per_image, _ray_point, fit_parametric,
                                   reprojection_residuals)
from core.calib.pose import pose_from_model, refine_pose_pixels
from core.calib.record import SplineRecord
from core.calib.result import Calibration
from core.calib.spline_bundle import bundle_spline
from core.errors import RaycalError
from core.jobs import Cancelled, Reporter
from core.models.spline import MIN_KNOTS, SplineModel, base_coordinates

STARTS = ("fisheye", "unified", "pinhole")
KNOT_CHOICES = (4, 6, 9, 13, 19)
SMOOTHNESS_CHOICES = (0.01, 0.1, 1.0)
NO_CORRECTION = 0       # the candidate "no correction": the parametric start itself
INNER_FOLDS = 3
INNER_NFEV = 20
KNOT_TOLERANCE = 0.01
PATIENCE = 2           # knot counts in a row without gain that end the search (cv_grid)
SIGNIFICANCE = 2.0      # standard errors by which a correction must beat none (pick_candidate)
MARGIN = 0.05
ANGLE_MARGIN = 1.1
XI_GRID = np.linspace(0.0, 3.0, 31)
CV_PENALTY = 5.0        # an unposed held-out image counts at this × the median error


def _start_samples(start, size, obs_pixels) -> tuple[np.ndarray, np.ndarray]:
    """(pixels (M, 2), unit directions (M, 3)) of a grid over the image and of the
    observed pixels, where the start model has rays no further from the axis than
    ``ANGLE_MARGIN`` × the widest observed ray (a start extrapolated far beyond the data
    would stretch the domain and waste the knots)."""
    w, h = size
    gu, gv = np.meshgrid(np.linspace(-0.5, w - 0.5, 81), np.linspace(-0.5, h - 0.5, 61))
    px = np.concatenate([np.column_stack([gu.ravel(), gv.ravel()]), obs_pixels])
    d = start.unproject(px)[1]
    ok = np.isfinite(d).all(axis=1)
    theta = np.arccos(np.clip(d[:, 2], -1.0, 1.0))
    seen = theta[len(px) - len(obs_pixels):]
    if len(seen) and np.isfinite(seen).any():
        ok &= theta <= min(0.95 * np.pi, ANGLE_MARGIN * np.nanmax(seen))
    if ok.sum() < 16:
        raise CalibrationError("the start model has too few rays over the image to fit a spline")
    return px[ok], d[ok]


def fit_base(px: np.ndarray, d: np.ndarray, c: np.ndarray) -> tuple[float, np.ndarray]:
    """(ξ, (fx, fy)) of the unified camera closest to pixels px (M, 2) of directions
    d (M, 3) with principal point c (2,) (ξ over ``XI_GRID``, f in closed form): the
    spline coordinates then grow like the pixel radius, so uniform knots are uniform
    over the image."""
    best = None
    for xi in XI_GRID:
        q = base_coordinates(d, xi)
        if not np.isfinite(q).all():
            continue
        f = ((px - c) * q).sum(axis=0) / (q * q).sum(axis=0)
        cost = float(((px - c - f * q) ** 2).sum())
        if np.all(f > 0) and (best is None or cost < best[0]):
            best = (cost, float(xi), f)
    if best is None:
        raise CalibrationError("the start model's rays fit no spline base")
    return best[1], best[2]


def radial_range(start, xi: float, obs_pixels: np.ndarray) -> tuple[float, float]:
    """(ρ₀, ρ₁): the radii of spline coordinates q(ξ) the observed pixels (N, 2) reach
    through the ``start`` model, widened by ``MARGIN`` of their span each side (the
    profile is held constant beyond: there no data shapes it)."""
    rho = np.linalg.norm(base_coordinates(start.unproject(obs_pixels)[1], xi), axis=1)
    rho = rho[np.isfinite(rho)]
    if len(rho) < 2 or np.ptp(rho) <= 0:
        raise CalibrationError("the observations span no range of ray angles for a radial profile")
    pad = MARGIN * np.ptp(rho)
    return max(0.0, rho.min() - pad), rho.max() + pad


def spline_from_model(start, size, nx: int, obs_pixels=np.zeros((0, 2)),
                      radial: int = 0) -> SplineModel:
    """The SplineModel equal to central model ``start`` (zero correction) with ``nx``
    control points across x, over the image of ``size`` (w, h) px, and a radial profile
    of ``radial`` control points (0: none) over the observed radii (step 2)."""
    if int(nx) < MIN_KNOTS:
        raise CalibrationError(f"the spline needs at least {MIN_KNOTS} knots across, got {nx}")
    obs_pixels = np.asarray(obs_pixels, float).reshape(-1, 2)
    px, d = _start_samples(start, size, obs_pixels)
    c = np.array([getattr(start, "cx", (size[0] - 1) / 2), getattr(start, "cy", (size[1] - 1) / 2)])
    xi, f = fit_base(px, d, c)
    q = base_coordinates(d, xi)
    lo, hi = q.min(axis=0), q.max(axis=0)
    pad = MARGIN * (hi - lo)
    lo, hi = lo - pad, hi + pad
    ny = max(MIN_KNOTS, int(round(3 + (nx - 3) * (hi[1] - lo[1]) * f[1]
                                  / ((hi[0] - lo[0]) * f[0]))))
    rr = radial_range(start, xi, obs_pixels) if radial else (0.0, 1.0)
    return SplineModel(start, xi, (lo[0], hi[0], lo[1], hi[1]), np.zeros((ny, int(nx), 2)),
                       size, np.zeros(int(radial)), rr)


def radial_knots(nx: int) -> int:
    """Control points of the radial profile that goes with ``nx`` across x: as many (over
    the observed radii, a finer spacing than the grid's: the profile is 1-D, every
    observation informs it, and the ξ fit makes |q| grow like the pixel radius)."""
    return int(nx)


def fit_start(obs: Observations, size, starts=STARTS, reporter=None):
    """(name, model, R, t, RMS px) of the best parametric start (step 1)."""
    best, errors = None, []
    for name in starts:
        try:
            fit = fit_parametric(name, obs, size, reporter=reporter)
            model, R, t = fit.model, fit.R, fit.t
        except Cancelled:
            raise
        except (RaycalError, np.linalg.LinAlgError) as e:
            errors.append(f"{name}: {str(e).splitlines()[0] if str(e) else type(e).__name__}")
            continue
        r = reprojection_residuals(model, obs, R, t)
        rms = float(np.sqrt(np.mean(np.where(np.isfinite(r), r, 1e3) ** 2) * 2))
        if best is None or rms < best[4]:
            best = (name, model, R, t, rms)
    if best is None:
        raise CalibrationError("no parametric start for the spline model: " + "; ".join(errors))
    return best


def pick_start(obs: Observations, scored: Observations, size, starts=STARTS, reporter=None):
    """(name, its :func:`inner_folds`) of the parametric start of ``starts`` whose inner
    leave-images-out RMS (uncorrected, scored on ``scored``) is lowest. Chosen by held-out
    images, not by the in-sample RMS: the model with more parameters wins in sample and
    may predict worse (on ros_fisheye_mono_8x6 the unified model with a skew fits the
    images more closely than the fisheye model and predicts held-out images 8 % worse).
    Raises CalibrationError when no start fits any fold."""
    K = len(obs.image_ids)
    best = None
    for name in starts:
        if reporter is not None:
            reporter.check()
        folds = inner_folds(name, obs, size)
        if all(f[3] is None for f in folds):
            continue
        errs = [candidate_errors(f, scored, obs.image_ids, size, NO_CORRECTION, 0.0)
                for f in folds]
        rms = image_scores(folds, errs, K)[0]
        if best is None or rms < best[0]:
            best = (rms, name, folds)
    if best is None:
        raise CalibrationError("no parametric start for the spline model fits the training "
                               "images of any inner fold")
    return best[1], best[2]


def held_out_errors(model, obs: Observations, k: int, poses: dict | None = None) -> np.ndarray:
    """(n,) reprojection error lengths (px) of image k of ``obs`` posed with ``model``
    frozen — the outer comparison's test-pose fit (Cauchy-robust pose, then refined by
    reprojection); NaN when the image cannot be posed. poses: image index → (R, t) of
    this image under another candidate of the same fold (trained without it too): the
    reprojection refinement then starts there instead of from the robust pose (the same
    least-squares pose, found faster); updated with this pose."""
    px, X = obs.of(k)
    try:
        if poses is not None and k in poses:
            R, t = refine_pose_pixels(model, px, X, *poses[k])
        else:
            R, t = pose_from_model(model, px, X, policy="cauchy", reproject=True)
    except (RaycalError, np.linalg.LinAlgError):
        return np.full(len(px), np.nan)
    e = np.linalg.norm(model.project_observed(X @ R.T + t, px) - px, axis=1)
    if poses is not None and np.isfinite(e).all():
        poses[k] = (R, t)
    return e


def pooled_rms(errors: np.ndarray) -> float:
    """RMS of error lengths, NaN (unpredicted) counted at ``CV_PENALTY`` × the median."""
    good = np.isfinite(errors)
    if not good.any():
        return float("inf")
    e = np.where(good, errors, CV_PENALTY * np.median(errors[good]))
    return float(np.sqrt(np.mean(e ** 2)))


def subset(obs: Observations, keep: np.ndarray) -> Observations:
    """The observations of the images ``keep`` (indices into obs.image_ids), re-indexed."""
    m = np.isin(obs.image_index, keep)
    remap = np.full(len(obs.image_ids), -1)
    remap[keep] = np.arange(len(keep))
    return Observations(tuple(obs.image_ids[i] for i in keep), obs.pixels[m], obs.points[m],
                        remap[obs.image_index[m]], obs.rows[m],
                        None if obs.weights is None else obs.weights[m])


def inner_folds(start: str, obs: Observations, size, folds: int = INNER_FOLDS,
                reporter=None) -> list[tuple]:
    """The inner folds (image i in fold i mod ``folds``, as the outer comparison's), each
    (training image indices, test image indices, training Observations, the parametric
    ``start`` refitted on the training images alone or None when it fails): nothing
    computed with a fold's test images reaches its candidates."""
    K = len(obs.image_ids)
    out = []
    for f in range(min(folds, K)):
        test = np.arange(f, K, min(folds, K))
        train = np.setdiff1d(np.arange(K), test)
        sub = subset(obs, train)
        try:
            fit = fit_parametric(start, sub, size, reporter=reporter)
        except (RaycalError, np.linalg.LinAlgError):
            fit = None
        out.append((train, test, sub, fit))
    return out


def candidate_errors(fold: tuple, scored: Observations, ids, size, nx: int,
                     smoothness: float, cancel=None, cache=None,
                     poses=None) -> list[np.ndarray]:
    """Held-out error lengths (px) of one candidate on one inner fold, one array per test
    image (``ids[k]`` for k in the fold's test indices, scored on every observation
    ``scored`` holds of it): the fold's parametric start itself (``nx`` =
    ``NO_CORRECTION``), or its spline with ``nx`` knots refined on the fold's training
    images at ``smoothness``. cache: a dict kept for this fold and ``nx`` (the
    zero-correction spline does not depend on the smoothness); poses: the fold's test
    poses of the previous candidate (:func:`held_out_errors`)."""
    _, test, sub, fit = fold
    ks = [scored.image_ids.index(ids[k]) for k in test]
    if fit is None:
        return [np.full(int((scored.image_index == k).sum()), np.nan) for k in ks]
    model = fit.model
    if nx != NO_CORRECTION:
        cache = {} if cache is None else cache
        if "m0" not in cache:
            cache["m0"] = spline_from_model(fit.model, size, nx, sub.pixels, radial_knots(nx))
        model = bundle_spline(cache["m0"], sub, fit.R, fit.t, smoothness=smoothness,
                              max_nfev=INNER_NFEV, cancel=cancel)[0]
    return [held_out_errors(model, scored, k, poses) for k in ks]


def image_scores(folds: list, errors: list[list[np.ndarray]], K: int) -> tuple[float, np.ndarray]:
    """(pooled RMS px, (K,) sum of squared errors px² per image, NaN for an image no fold
    tests) of one candidate's held-out ``errors`` (per fold, per test image); unpredicted
    errors count at ``CV_PENALTY`` × the median."""
    flat = np.concatenate([e for errs in errors for e in errs])
    good = np.isfinite(flat)
    pen = CV_PENALTY * np.median(flat[good]) if good.any() else np.inf
    sse = np.full(K, np.nan)
    for fold, errs in zip(folds, errors):
        for k, e in zip(fold[1], errs):
            sse[k] = np.sum(np.where(np.isfinite(e), e, pen) ** 2)
    return pooled_rms(flat), sse


def cv_grid(folds: list, obs: Observations, size, choices=KNOT_CHOICES,
            smoothness=SMOOTHNESS_CHOICES, fallback: bool = True, scored=None,
            reporter=None):
    """({(nx, smoothness): inner leave-images-out RMS px}, {same key: (K,) squared error
    per image}) over ``folds`` (:func:`inner_folds`), with ``fallback`` also
    ``(NO_CORRECTION, inf)``: the parametric start alone (step 3). The knot counts are
    tried in increasing order, each at every smoothness; the search stops after
    ``PATIENCE`` counts in a row whose best does not lower the best spline RMS so far by
    more than ``KNOT_TOLERANCE`` (a mirror's residual field may need fine knots before
    the curve falls; finer grids then only cost time). scored: the Observations the
    held-out images are scored on (default ``obs``; the comparison scores every active
    corner, the fits leave out those of weight 0)."""
    cancel = reporter and reporter.cancel
    scored = obs if scored is None else scored
    starts: dict = {}                  # (fold, nx) → its zero-correction spline
    poses: dict = {}                   # fold → its test images' last poses

    def errors(fold, nx, s):
        return candidate_errors(fold, scored, obs.image_ids, size, nx, s, cancel,
                                starts.setdefault((id(fold), nx), {}),
                                poses.setdefault(id(fold), {}))

    return knot_search(errors, folds, len(obs.image_ids), choices, smoothness, fallback,
                       reporter, "spline")


def knot_search(errors, folds: list, K: int, choices, smoothness, fallback: bool, reporter,
                label: str):
    """The search of :func:`cv_grid` for any smooth model: ``errors(fold, nx, s)`` → the
    fold's held-out errors of candidate (nx knots, smoothness s); K images. Returns
    (curve, per_image) as :func:`cv_grid`."""
    curve, per_image = {}, {}

    def score(key):
        curve[key], per_image[key] = image_scores(folds, [errors(f, *key) for f in folds], K)

    if fallback:
        score((NO_CORRECTION, float("inf")))
    best, stale = np.inf, 0
    for nx in sorted(choices):
        level = [(int(nx), float(s)) for s in sorted(smoothness)]
        for key in level:
            score(key)
        if reporter:
            reporter.step(f"{label}: {nx} knots, inner CV RMS "
                          + ", ".join(f"{curve[k]:.3f} px (smoothness {k[1]:g})" for k in level))
        low = min(curve[k] for k in level)
        stale = stale + 1 if low >= best * (1 - KNOT_TOLERANCE) else 0
        if stale >= PATIENCE:
            break
        best = min(best, low)
    return curve, per_image


def significant(per_image: dict, key, base) -> bool:
    """Whether candidate ``key`` predicts the held-out images better than ``base`` beyond
    their scatter: the mean per-image decrease of the squared error exceeds
    ``SIGNIFICANCE`` standard errors (a paired comparison over the same images; with a
    few dozen images the pooled RMS of the candidates differs by noise alone); over the
    images the folds test (:func:`image_scores`)."""
    d = per_image[base] - per_image[key]
    d = d[np.isfinite(d)]
    if len(d) < 3:
        return False
    se = np.std(d, ddof=1) / np.sqrt(len(d))
    return bool(np.mean(d) > SIGNIFICANCE * se)


def pick_candidate(curve: dict, per_image: dict | None = None,
                   tolerance: float = KNOT_TOLERANCE) -> tuple[int, float]:
    """The simplest (nx, smoothness) of ``curve`` whose RMS is within ``tolerance`` of the
    lowest: no correction first, then fewer knots, then a stiffer penalty. With
    ``per_image`` (:func:`cv_grid`), a correction competes only when it is
    :func:`significant` against no correction."""
    none = (NO_CORRECTION, float("inf"))
    keys = list(curve)
    if per_image is not None and none in curve:
        keys = [k for k in keys if k == none or significant(per_image, k, none)]
    best = min(curve[k] for k in keys)
    ok = [k for k in keys if curve[k] <= best * (1 + tolerance)]
    return min(ok, key=lambda k: (k[0] != NO_CORRECTION, k[0], -k[1]))


def knot_curve(curve: dict) -> dict:
    """{nx: the lowest RMS over the smoothness values} of a :func:`cv_grid` curve (the
    record's ``cv_curve``; key ``NO_CORRECTION``: the parametric start alone)."""
    out: dict = {}
    for (nx, _), v in curve.items():
        out[nx] = min(v, out.get(nx, np.inf))
    return dict(sorted(out.items()))


def check_spline_args(size, knots, smoothness) -> None:
    """Raise CalibrationError unless the image size (w, h) is known, ``knots`` is None or
    an integer ≥ MIN_KNOTS and ``smoothness`` None or a finite number ≥ 0."""
    if len(size) != 2:
        raise CalibrationError("the image size is unknown; give image_size")
    if knots is not None and (int(knots) != knots or knots < MIN_KNOTS):
        raise CalibrationError(f"spline knots must be an integer ≥ {MIN_KNOTS}, got {knots!r}")
    if smoothness is not None and not (np.isfinite(smoothness) and smoothness >= 0):
        raise CalibrationError(f"spline smoothness must be a finite number ≥ 0, got {smoothness!r}")


def fit_inputs(matches, image_size, exclude, knots, smoothness, name: str,
               knot_choices=KNOT_CHOICES, smooth_choices=SMOOTHNESS_CHOICES):
    """The inputs of a smooth model's fit (model ``name``, for the messages): (image size
    (w, h), the Observations of the images not in ``exclude``, the knot and smoothness
    candidates — the given value alone, else all of ``knot_choices`` /
    ``smooth_choices`` — and whether either is searched). Raises
    CalibrationError on bad arguments (:func:`check_spline_args`) or below 3 images."""
    size = tuple(image_size or matches.image_size or ())
    check_spline_args(size, knots, smoothness)
    obs = Observations.from_matches(matches, exclude)
    if len(obs.image_ids) < 3:
        raise CalibrationError(f"the {name} model needs at least 3 images, got {len(obs.image_ids)}")
    k_choices = tuple(knot_choices) if knots is None else (int(knots),)
    s_choices = tuple(smooth_choices) if smoothness is None else (float(smoothness),)
    return size, obs, k_choices, s_choices, knots is None or smoothness is None


def calibrate_spline(matches, *, image_size=None, exclude=(), knots: int | None = None,
                     smoothness: float | None = None, starts=STARTS, progress=None,
                     cancel=None) -> Calibration:
    """Fit the smooth central model to a match set (module docstring).

    knots: control points across x; smoothness: the curvature weight
    (:mod:`core.calib.spline_bundle`); each None is chosen by cross-validation on the
    images used (:data:`KNOT_CHOICES`, :data:`SMOOTHNESS_CHOICES`; with knots None the
    start without correction competes too). Returns a Calibration in the camera frame
    with a :class:`core.calib.record.SplineRecord`. Raises CalibrationError.
    """
    t0 = time.perf_counter()
    size, obs, k_choices, s_choices, search = fit_inputs(matches, image_size, exclude, knots,
                                                         smoothness, "spline")
    rep = Reporter(progress, cancel, total=len(starts) * 2 + 2 * INNER_FOLDS * search
                   + len(k_choices) * search + 1)
    scored = Observations.from_matches(matches, exclude, weighted=False)
    folds = None
    if search and len(starts) > 1:
        name, folds = pick_start(obs, scored, size, starts, rep)
        starts = (name,)
    name, start, R, t, start_rms = fit_start(obs, size, starts, rep)
    grid, per_image = {}, None
    if search:
        grid, per_image = cv_grid(folds or inner_folds(name, obs, size, reporter=rep), obs,
                                  size, k_choices, s_choices, fallback=knots is None,
                                  scored=scored, reporter=rep)
    nx, smooth = (pick_candidate(grid, per_image) if search
                  else (int(knots), float(smoothness)))
    model = spline_from_model(start, size, max(nx, MIN_KNOTS), obs.pixels,
                              radial_knots(nx) if nx != NO_CORRECTION else 0)
    if nx != NO_CORRECTION:
        model, R, t, _ = bundle_spline(model, obs, R, t, smoothness=smooth, cancel=cancel)
    rep.step(f"spline: {nx} knots and {model.radial.size} radial, smoothness {smooth:g}"
             if nx != NO_CORRECTION
             else f"spline: no correction (the {name} start predicts best)")
    res = reprojection_residuals(model, obs, R, t)
    warnings = []
    n_bad = int((~np.isfinite(res).all(axis=1)).sum())
    if n_bad:
        warnings.append(f"{n_bad} observations fall outside the spline model's domain")
    if nx == NO_CORRECTION:
        warnings.append(f"no spline correction: the inner cross-validation found none that "
                        f"predicts better than the {name} start, which the model equals")
    sizes = {im.image_id: len(im) for im in matches.images.values()}
    record = SplineRecord(start=name, start_rms_px=start_rms, knots=model.knots,
                          cv_curve=knot_curve(grid), smoothness=smooth,
                          n_params=int(model.coeffs.size + model.radial.size
                                       + 6 * len(obs.image_ids)),
                          n_residuals=int(2 * len(obs.pixels)))
    return Calibration(
        model=model, frame="camera", image_ids=obs.image_ids, R=R, t=t,
        residuals_px=_per_image(res, obs, sizes),
        ray_point=_per_image(_ray_point(model, obs, R, t), obs, sizes),
        outliers={i: np.zeros(sizes[i], bool) for i in obs.image_ids},
        used=_per_image(np.ones(len(obs.pixels), bool), obs, sizes),
        warnings=tuple(warnings), time_s=time.perf_counter() - t0, record=record)
