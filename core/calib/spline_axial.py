"""Calibration of the smooth axial and non-central models (``spline-axial``,
``spline-noncentral``: :mod:`core.models.spline_lines`).

Pipeline (docs/algorithms.md, "Smooth generic models"):

1. starts (:mod:`core.calib.spline_axial_start`): the central one — the parametric fit
   whose inner folds' held-out images are predicted best (:func:`core.calib.spline.pick_start`,
   as the central spline's; the lowest RMS when knots and smoothness are given) as the
   base, zero direction corrections and origin field — and, when the per-pixel pipeline
   of the same kind calibrates, the linear one (its rays fitted to the fields); the one
   whose refined model (the middle knot count) has the lower RMS is kept, and the folds
   of step 3 recompute it on their own training images (:func:`choose_start`,
   :func:`line_folds`);
2. the bundle adjustment of :mod:`core.calib.spline_axial_bundle` on the fields and poses
   (from the central start the fields pulled to zero, the base; from the linear one
   not: its fields carry the camera's departure from any central base);
   from the central start an axial model is first fitted as non-central, then moved onto
   the axis meeting its lines (:func:`core.calib.spline_axial_start.to_axial`) and refined
   as axial;
3. the knot count across x (ny from the image's aspect) and the smoothness, unless
   given: the central spline's inner cross-validation (:mod:`core.calib.spline`: the
   outer comparison's folds, the start refitted on each fold's training images, each
   held-out image posed with the model frozen and scored on every active corner), over
   ``KNOT_CHOICES`` × ``SMOOTHNESS_CHOICES`` and "no correction" (the parametric start
   itself), the same choice rule (:func:`core.calib.spline.pick_candidate`).

Every quantity is in px or unit-free (the bundle's penalties scale origins by the depth),
so the board's length unit does not change the result.

Synopsis::

    calib = calibrate_spline_lines(matches, "axial", image_size=(w, h))
    calib.model.axis, calib.record.cv_curve
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from core.calib.errors import CalibrationError
from core.calib.parametric import (Observations, _per_image, _ray_point, reprojection_residuals)
from core.calib.record import SplineRecord
from core.calib.result import Calibration
from core.calib.spline import (INNER_FOLDS, NO_CORRECTION, STARTS, fit_start, held_out_errors,
                               fit_inputs, inner_folds, knot_curve, knot_search,
                               pick_candidate, pick_start)
from core.calib.spline_axial_bundle import SMOOTHNESS, bundle_lines
from core.calib.image_regions import find_regions, parse_regions, stray_observations
from core.calib.spline import subset
from core.calib.spline_axial_start import (from_rays, lines_from_start, linear_rays,
                                           regional_fits, regional_rays, to_axial)
from core.errors import RaycalError
from core.jobs import Cancelled, Reporter
from core.models.spline import MIN_KNOTS

KINDS = ("axial", "noncentral")
KNOT_CHOICES = (4, 6, 9, 13)
#: from the linear start the direction field carries the camera's whole departure from
#: the base, not a small correction, and the curvature penalty's bias grows with it: a
#: weight a decade below the central spline's lowest is offered (a pushbroom, σ 0.3 px,
#: 6 knots: held out at 1.16 × the true camera at 0.01, 1.04 × at 0.001, 1.28 × at 0)
SMOOTHNESS_CHOICES = (0.001, 0.01, 0.1)
INNER_NFEV = 20


def refine(model, obs, R, t, kind: str, smoothness: float = SMOOTHNESS, max_nfev: int = 100,
           cancel=None, pull: bool = True):
    """(model, R, t): the bundle adjustment of ``model`` and the poses (``pull``: the
    fields pulled to zero, :mod:`core.calib.spline_axial_bundle`); a non-central start
    of an axial ``kind`` is refined, moved onto its axis (:func:`to_axial`) and refined
    again as axial (step 2)."""
    if model.kind != kind:
        model, R, t, _ = bundle_lines(model, obs, R, t, smoothness=smoothness,
                                      max_nfev=max_nfev, cancel=cancel, pull=pull)
        model, R, t = to_axial(model, R, t, obs.pixels)
    model, R, t, _ = bundle_lines(model, obs, R, t, smoothness=smoothness, max_nfev=max_nfev,
                                  cancel=cancel, pull=pull)
    return model, R, t


def fit_candidate(start, obs, size, nx: int, kind: str, smoothness: float,
                  max_nfev: int = 100, cancel=None, regions=()):
    """(model, R, t) of the line model with ``nx`` knots (across each of ``regions``)
    refined from ``start`` = (method, (base, R, t), rays | None): "central" (zero
    fields) or "linear" / "regional" (:func:`core.calib.spline_axial_start.from_rays`)."""
    _, (base, R, t), rays = start
    if rays is None:
        model = lines_from_start(base, size, nx, "noncentral")
    else:
        model, R, t = from_rays(base, size, nx, kind, rays, obs, smoothness, regions)
    return refine(model, obs, R, t, kind, smoothness, max_nfev, cancel, pull=rays is None)


def rms_of(model, obs, R, t) -> float:
    """Reprojection RMS px (per coordinate), an observation without one at 1000 px."""
    r = reprojection_residuals(model, obs, R, t)
    return float(np.sqrt(np.mean(np.where(np.isfinite(r), r, 1e3) ** 2)))


def choose_start(matches, obs, size, kind, base_fit, nx, smoothness, exclude, cancel=None):
    """(start, warnings): the central start and, when the per-pixel pipeline calibrates,
    the linear one; the one whose refined line model (``nx`` knots: the middle of the
    knot choices, ``INNER_NFEV`` evaluations) has the lower RMS."""
    central = ("central", base_fit, None)
    try:
        rays = linear_rays(matches, kind, size, exclude, cancel)
    except Cancelled:
        raise
    except (RaycalError, np.linalg.LinAlgError) as e:
        return central, [f"the per-pixel {kind} start failed ({str(e).splitlines()[0]}); "
                         "started from the central fit"]
    best = None
    for st in (central, ("linear", base_fit, rays)):
        try:
            m, R, t = fit_candidate(st, obs, size, nx, kind, smoothness, INNER_NFEV, cancel)
            rms = rms_of(m, obs, R, t)
        except Cancelled:
            raise
        except (RaycalError, np.linalg.LinAlgError):
            continue
        if best is None or rms < best[0]:
            best = (rms, st)
    if best is None:
        raise CalibrationError(f"spline-{kind}: neither the central nor the linear start refines")
    return best[1], []


def line_folds(start, matches, obs, size, kind, name, exclude, reporter=None,
               folds=None) -> list[tuple]:
    """The inner folds of :func:`core.calib.spline.inner_folds` (``folds``: those already
    computed for the parametric start ``name``), each (train, test, training
    Observations, its start of the method of ``start`` computed on its training images
    alone, or None when that fails: a fold whose per-pixel pipeline fails on its fewer
    images says nothing of how the kept start's refinements predict (scored from the
    central start instead, its candidates all failed alike, 2.9 px on a pushbroom, and
    hid the other folds' curve; scored as unpredicted, its penalty, 5 × each candidate's
    median error, flattened the curve), so the knot search leaves it out, every
    candidate alike."""
    out = []
    for train, test, sub, fit in folds or inner_folds(name, obs, size, reporter=reporter):
        st = None
        if fit is not None:
            st = (start[0], (fit.model, fit.R, fit.t), None)
            if start[2] is not None:
                skip = set(exclude) | {obs.image_ids[k] for k in test}
                try:
                    st = (st[0], st[1], linear_rays(matches, kind, size, skip))
                except (RaycalError, np.linalg.LinAlgError):
                    st = None
        out.append((train, test, sub, st))
    return out


def candidate_errors(fold, scored, ids, size, kind, nx, smoothness, cancel=None, regions=()):
    """Held-out error lengths (px), one array per test image of the inner ``fold``
    (:func:`line_folds`), of the candidate (nx, smoothness); nx = ``NO_CORRECTION``: the
    fold's parametric start itself."""
    _, test, sub, start = fold
    ks = [scored.image_ids.index(ids[k]) for k in test]
    if start is None:
        return [np.full(int((scored.image_index == k).sum()), np.nan) for k in ks]
    model = start[1][0]
    if nx != NO_CORRECTION:
        try:
            model = fit_candidate(start, sub, size, nx, kind, smoothness, INNER_NFEV, cancel,
                                  regions)[0]
        except Cancelled:
            raise
        except (RaycalError, np.linalg.LinAlgError):
            return [np.full(int((scored.image_index == k).sum()), np.nan) for k in ks]
    return [held_out_errors(model, scored, k) for k in ks]


def cv_grid(folds, obs, scored, size, kind, choices=KNOT_CHOICES,
            smoothness=SMOOTHNESS_CHOICES, reporter=None, regions=()):
    """({(nx, smoothness): inner CV RMS px}, {key: (K,) squared error per image}), with
    the candidate "no correction" (not with ``regions``: the one base of the image is
    no camera of the rig); knot counts in increasing order, stopping after
    ``PATIENCE`` in a row that do not lower the best by ``KNOT_TOLERANCE`` (as
    :func:`core.calib.spline.cv_grid`)."""
    cancel = reporter and reporter.cancel

    def errors(fold, nx, s):
        return candidate_errors(fold, scored, obs.image_ids, size, kind, nx, s, cancel, regions)

    return knot_search(errors, folds, len(obs.image_ids), choices, smoothness, not regions,
                       reporter, f"spline-{kind}")


def regional_start(obs, size, regions, starts, reporter=None):
    """(("regional", (base, None, None), rays), the per-region fits): the start of a
    line model with ``regions`` (:func:`core.calib.spline_axial_start.regional_rays`),
    its base region 0's parametric fit."""
    fits = regional_fits(obs, size, regions, starts, reporter)
    return ("regional", (fits[0][2], None, None), regional_rays(fits, size, regions)), fits


def regional_folds(obs, size, regions, fits, reporter=None) -> list[tuple]:
    """The inner folds of :func:`line_folds` for a regional start: each fold's regions
    refitted on its training images alone with the parametric families ``fits`` chose
    (None when that fails). The regions themselves are those of every training image."""
    K = len(obs.image_ids)
    n = min(INNER_FOLDS, K)
    out = []
    for f in range(n):
        test = np.arange(f, K, n)
        train = np.setdiff1d(np.arange(K), test)
        sub = subset(obs, train)
        try:
            fs = [regional_fits(sub, size, (rect,), (fit[1],), reporter)[0]
                  for rect, fit in zip(regions, fits)]
            st = ("regional", (fs[0][2], None, None), regional_rays(fs, size, regions))
        except (RaycalError, np.linalg.LinAlgError):
            st = None
        out.append((train, test, sub, st))
    return out


def calibrate_spline_lines(matches, kind: str, *, image_size=None, exclude=(),
                           knots: int | None = None, smoothness: float | None = None,
                           starts=STARTS, regions=None, progress=None,
                           cancel=None) -> Calibration:
    """Fit ``spline-axial`` (kind "axial") or ``spline-noncentral`` (module docstring).

    knots, smoothness: as :func:`core.calib.spline.calibrate_spline` (None: chosen by
    the inner cross-validation); regions: the image regions with a field each
    (:func:`core.calib.image_regions.parse_regions`: None / "auto" found from the data
    by :func:`core.calib.image_regions.find_regions`, "none", tiles "2x1", or
    rectangles). Returns a Calibration in the base camera's frame (region 0's camera,
    with regions) with a :class:`core.calib.record.SplineRecord`. Raises
    CalibrationError.
    """
    if kind not in KINDS:
        raise CalibrationError(f"unknown smooth line model kind {kind!r}; choose one of {', '.join(KINDS)}")
    t0 = time.perf_counter()
    size, obs, k_choices, s_choices, search = fit_inputs(
        matches, image_size, exclude, knots, smoothness, f"spline-{kind}",
        KNOT_CHOICES, SMOOTHNESS_CHOICES)
    rep = Reporter(progress, cancel, total=len(starts) * 2 + 2 * INNER_FOLDS * search
                   + len(k_choices) * search + 2)
    scored = Observations.from_matches(matches, exclude, weighted=False)
    regions = parse_regions(regions, size)
    if regions is None:
        regions = find_regions(obs.pixels, obs.points, obs.image_index, size)
    middle = (sorted(k_choices)[len(k_choices) // 2], min(s_choices))
    if regions:
        stray = stray_observations(obs.pixels, obs.points, obs.image_index, regions)
        if stray.any():
            w = np.ones(len(stray)) if obs.weights is None else np.array(obs.weights, float)
            obs = dataclasses.replace(obs, weights=np.where(stray, 0.0, w))
        start, fits = regional_start(obs, size, regions, starts, rep)
        name, base = "regional " + "/".join(f[1] for f in fits), start[1][0]
        n = np.array([len(f[0].pixels) for f in fits])
        start_rms = float(np.sqrt(np.sum(n * np.array([f[5] for f in fits]) ** 2) / n.sum()))
        warnings = [f"{len(regions)} image regions, a line field each: "
                    + ", ".join(f"({u0:g}, {v0:g})–({u1:g}, {v1:g}) px"
                                for u0, v0, u1, v1 in regions)
                    + (f"; {int(stray.sum())} observations beside a region border, linked to "
                       "the board across it, left out of the fit" if stray.any() else "")]
    else:
        pfolds = None
        if search and len(starts) > 1:
            name, pfolds = pick_start(obs, scored, size, starts, rep)
            starts = (name,)
        name, base, R, t, start_rms = fit_start(obs, size, starts, rep)
        start, warnings = choose_start(matches, obs, size, kind, (base, R, t), *middle,
                                       exclude, cancel)
    rep.step(f"spline-{kind}: {start[0]} start")
    grid = {}
    if search:
        folds = (regional_folds(obs, size, regions, fits, rep) if regions else
                 line_folds(start, matches, obs, size, kind, name, exclude, reporter=rep,
                            folds=pfolds))
        started = [f for f in folds if f[3] is not None]
        if started:
            if len(started) < len(folds):
                warnings.append(f"{len(folds) - len(started)} of {len(folds)} inner folds do not "
                                f"reproduce the {start[0]} start on their training images: "
                                "the knots are chosen on the others' held-out images")
            grid, per_image = cv_grid(started, obs, scored, size, kind, k_choices, s_choices,
                                      reporter=rep, regions=regions)
            nx, smooth = pick_candidate(grid, per_image)
        else:
            nx, smooth = middle
            warnings.append(f"no inner fold reproduces the {start[0]} start on its training "
                            f"images: {nx} knots, smoothness {smooth:g}, not chosen by "
                            "cross-validation")
    else:
        nx, smooth = int(knots), float(smoothness)
    if nx != NO_CORRECTION:
        model, R, t = fit_candidate(start, obs, size, nx, kind, smooth, cancel=cancel,
                                    regions=regions)
        rep.step(f"spline-{kind}: {nx} knots, smoothness {smooth:g}")
    else:
        model = lines_from_start(base, size, MIN_KNOTS, kind)
        warnings.append(f"no spline correction: the inner cross-validation found no line field "
                        f"that predicts better than the {name} start, which the model equals")
    res = reprojection_residuals(model, obs, R, t)
    n_bad = int((~np.isfinite(res).all(axis=1)).sum())
    if n_bad:
        warnings.append(f"{n_bad} observations have no reprojection under the spline-{kind} model")
    sizes = {im.image_id: len(im) for im in matches.images.values()}
    n_model = model.dcoeffs.size + model.ocoeffs.size + 2 * (kind == "axial")
    record = SplineRecord(start=name if start[0] != "linear" else f"linear {kind}",
                          start_rms_px=start_rms, knots=model.knots,
                          cv_curve=knot_curve(grid), smoothness=smooth,
                          n_params=int(n_model + 6 * len(obs.image_ids)),
                          n_residuals=int(2 * len(obs.pixels)))
    return Calibration(
        model=model, frame="camera", image_ids=obs.image_ids, R=R, t=t,
        residuals_px=_per_image(res, obs, sizes),
        ray_point=_per_image(_ray_point(model, obs, R, t), obs, sizes),
        outliers={i: np.zeros(sizes[i], bool) for i in obs.image_ids},
        used=_per_image(np.ones(len(obs.pixels), bool), obs, sizes),
        warnings=tuple(warnings), time_s=time.perf_counter() - t0, record=record)
