"""Complete generic calibration with many grids: the pipeline (docs/algorithms.md §5.1–§5.6).

Pipeline, each step recorded as a :class:`core.calib.result.ChainStep` so the GUI can replay it:

1. **Pixel table** (docs/algorithms.md §6): the grids' matches grouped at identical pixels (dense
   matches) or interpolated at the union of the feature pixels (sparse corners),
   :func:`core.calib.pixels.build_pixel_table`.
2. **Reference grid** (§5.1, :mod:`core.calib.overlap`): the grid overlapping the most
   others; the overlap matrix and the suggestion are kept in ``record``.
3. **Start** (:mod:`core.calib.starts`): the kind's linear solution, the central one
   (§5.6), the plane-based linear pushbroom, or the poses of a calibration on more
   grids (``init``, cross-validation folds).
4. **Chaining** (§5.2–§5.3, :mod:`core.calib.grow`): the unused grids posed one by one
   against the known rays, the rays refit, ray–point bundle adjustments as it grows.
5. **Sides and mirror** (:mod:`core.calib.sides`): the user's side flips of planar grids
   and the mirror convention.
6. **Finish** (§5.5, :mod:`core.calib.finish`): the final ray–point and
   reprojection-weighted bundle adjustment, outliers judged and dropped (``robust``),
   the :class:`Calibration` assembled.

Outliers (``robust=True``): matches that disagree with their image neighbours are kept
out of the start and the chaining (:func:`core.calib.outliers.suspects`), poses are
found by LO-RANSAC, the BA uses a robust loss, and at the end every observation is
judged against the robust noise scale.

The choice between starts (:func:`calibrate_generic`): a central run uses its linear
start. An axial or non-central run tries, in order, the pushbroom start (on planar grids
where one pixel coordinate is affine in the target coordinates), its own linear start
(falling back to the §5.6 pipeline — central initialisation → central chaining → the
centre constraint dropped → axial / non-central BA — when ill-conditioned), the
central initialisation with the chaining against axial / non-central rays
("central-init"; a stereo pair chained on one centre can end in a wrong basin), and the
§5.6 pipeline when every run so far is suspect; a later run is kept only when clearly
better.

Frames: the result is in the reference grid's frame ("grid:0"): X = R Q + t.

Synopsis::

    cal = calibrate_generic(matches, "central", image_size=(w, h))
    cal.rms_px(); cal.steps; cal.record.reference
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from core.calib.axis import fit_axis
from core.calib.bundle import RayProblem, RayState
from core.calib.chain_state import ChainState
from core.calib.degeneracy import DegenerateConfiguration
from core.calib.errors import CalibrationError
from core.calib.finish import assemble, final_bundle
from core.calib.grow import grow_chain, seed_chain, switch_kind
from core.calib.options import KINDS, ChainOptions
from core.calib.outliers import suspects
from core.calib.overlap import hull_areas, overlap_matrix, suggest_reference, units_per_pixel
from core.calib.pixels import build_pixel_table
from core.calib.pushbroom import MIN_POINTS, track_coordinate
from core.calib.reprojection import reprojection_weights
from core.calib.result import Calibration
from core.calib.sides import SIDE_FLIP, apply_mirror, side_flip_set
from core.calib.starts import linear_start, pushbroom_start, warm_start
from core.jobs import Reporter
from core.matches import MatchSet, observation_weights

__all__ = ["KINDS", "SIDE_FLIP", "CalibrationError", "ChainOptions", "bundle_problem",
           "calibrate_generic", "fit_axis", "hull_areas", "overlap_matrix",
           "suggest_reference", "units_per_pixel"]

SUSPECT_OUTLIERS = 0.05    # an axial / non-central run flagging more is re-run from central
SUSPECT_PENALTY = 1.5      # a suspect run's median error counts this much more among the starts


# --- the public entry point ----------------------------------------------------------------------
def calibrate_generic(matches: MatchSet, kind: str, *, image_size=None, reference=None,
                      exclude=(), bundle: bool = True, robust: bool = True,
                      pixel_mode: str = "auto", flips: tuple[str, ...] = (),
                      mirror: bool = False, init: Calibration | None = None,
                      progress=None, cancel=None) -> Calibration:
    """Complete generic calibration of a match set (see the module docstring).

    matches: images (grids) with pixel ↔ target point matches; kind: "central",
    "axial" or "noncentral"; image_size … mirror: the :class:`ChainOptions` (image_size
    (w, h) px defaults to ``matches.image_size``; the flipped grids are in
    ``record.flipped``, the steps' messages and a warning); init: a calibration of the
    same kind on these grids and more (a cross-validation fold's full-data fit): its
    poses replace the start and the chaining, then the final bundle adjustment runs on
    these grids alone (a fresh start when they do not fit); progress(done, total,
    message), cancel: see core.jobs.

    Axial and non-central runs choose between starts: the first one is kept unless a
    later one's median reprojection error over all observations (× ``SUSPECT_PENALTY``
    when more than ``SUSPECT_OUTLIERS`` of them are flagged) is clearly smaller, with a
    warning naming them.

    Returns a :class:`Calibration` in the reference grid's frame ("grid:0"), with a
    :class:`core.models.GenericModel` and a :class:`core.calib.record.ChainRecord`.
    Raises CalibrationError (or core.calib.degeneracy.DegenerateConfiguration) with a
    one-line reason.
    """
    opts = ChainOptions(image_size=image_size, reference=reference,
                        exclude=tuple(str(e) for e in exclude), bundle=bundle, robust=robust,
                        pixel_mode=pixel_mode, flips=tuple(flips), mirror=mirror)
    if init is not None:
        if flips or mirror:
            raise CalibrationError("a warm start keeps the sides and the mirror convention of "
                                   "its calibration: no flips or mirror with init")
        try:
            return _run(matches, kind, "warm", opts, progress, cancel, warm=init)
        except CalibrationError:
            pass                       # the warm poses do not fit this subset: start afresh
    if kind == "central" or flips:
        return _run(matches, kind, "linear", opts, progress, cancel)
    return _choose_start(matches, kind, opts, progress, cancel)


def _choose_start(matches: MatchSet, kind: str, opts: ChainOptions, progress, cancel):
    """Run the axial / non-central starts in order and keep the best (module docstring)."""
    t0 = time.perf_counter()
    starts = ((["pushbroom"] if _looks_pushbroom(matches, opts.exclude) else [])
              + ["linear", "central-init", "central"])
    tried, notes, error, fell_back = [], [], None, False
    memo: dict = {}                               # _inputs, the same for every start
    for start in starts:
        if start == "central" and (fell_back or any(not bad for _, _, bad in tried)):
            continue                   # the linear start fell back to it, or one is sound
        try:
            cal = _run(matches, kind, start, opts, progress, cancel, memo=memo)
        except (CalibrationError, DegenerateConfiguration) as e:
            notes.append((start, f"the {kind} {start} start failed ({e})"))
            error = e
            continue
        frac = cal.n_outliers() / max(1, _n_active(matches, opts.exclude))
        tried.append((cal, start, frac > SUSPECT_OUTLIERS))
        if start == "linear":
            fell_back = cal.record.pipeline.startswith("central")
        if frac > SUSPECT_OUTLIERS:
            notes.append((start, f"the {kind} {start} start led to a poor calibration ({frac:.0%}"
                          f" of the observations flagged as outliers, median error "
                          f"{_median_error(cal):.3g} px)"))
        elif start == "pushbroom":
            break
    if not tried:
        raise error

    def score(c):
        return _median_error(c[0]) * (SUSPECT_PENALTY if c[2] else 1.0)

    best = tried[0]
    for c in tried[1:]:                # a later start must be clearly better
        if score(c) < 0.9 * score(best) - 1e-9:
            best = c
    cal, start, _ = best
    before = starts[:starts.index(start)]           # the starts passed over, in order
    kept = [n for st, n in notes if st in before]
    if best is not tried[0] and not any(st == tried[0][1] for st, _ in notes):
        kept.append(f"the {kind} {tried[0][1]} start gave a median error of "
                    f"{_median_error(tried[0][0]):.3g} px")
    if kept:
        kept.append(f"kept the {start} start (median error {_median_error(cal):.3g} px"
                    + (", docs/algorithms.md §5.6)" if start == "central" else ")"))
    return replace(cal, warnings=tuple(cal.warnings) + tuple(kept),
                   time_s=time.perf_counter() - t0)


def _grids_of(matches: MatchSet, exclude) -> list:
    excl = {str(e) for e in exclude}
    unknown = excl - set(matches.ids())
    if unknown:
        raise CalibrationError(f"cannot exclude unknown image(s): {', '.join(sorted(unknown))}")
    grids = []
    for im in matches.accepted():
        if im.image_id in excl:
            continue
        m = im.active_mask & (observation_weights(im) > 0)   # unstable corners left out
        grids.append((im.image_id, im.pixels[m], im.points[m]))
    return grids


def _table_weights(table, matches: MatchSet, decimals: int = 6) -> np.ndarray:
    """(K, P) weight of each table entry: :func:`core.matches.observation_weights` of the
    grid's own corner at that pixel (docs/algorithms.md §6.1), 1 for interpolated entries."""
    W = np.ones(table.Q.shape[:2])
    lookup = {tuple(p): i for i, p in enumerate(np.round(table.pixels, decimals))}
    for k, iid in enumerate(table.image_ids):
        im = matches[str(iid)]
        w = observation_weights(im)
        for q, wi in zip(np.round(im.pixels, decimals), w):
            p = lookup.get(tuple(q))
            if p is not None and wi > 0 and not table.interpolated[k, p]:
                W[k, p] = wi
    return W


def _looks_pushbroom(matches: MatchSet, exclude) -> bool:
    """Planar grids on which one pixel coordinate is affine in the target coordinates:
    a linear pushbroom's track (:func:`core.calib.pushbroom.track_coordinate`)."""
    grids = _grids_of(matches, exclude)
    if len(grids) < 3 or any(len(px) < MIN_POINTS or np.any(X[:, 2] != 0)
                             for _, px, X in grids):
        return False
    return track_coordinate(grids) is not None


def _n_active(matches: MatchSet, exclude) -> int:
    excl = {str(e) for e in exclude}
    return int(sum(im.active_mask.sum() for im in matches.accepted()
                   if str(im.image_id) not in excl))


def _median_error(cal: Calibration) -> float:
    """Median reprojection error (px) over all observations, outliers included; an
    observation without a prediction counts as infinitely wrong."""
    e = np.concatenate([np.linalg.norm(r, axis=1) for r in cal.residuals_px.values()])
    return float(np.median(np.where(np.isfinite(e), e, np.inf))) if len(e) else np.inf


# --- one run of the pipeline ------------------------------------------------------------------
def _inputs(matches: MatchSet, opts: ChainOptions) -> tuple:
    """What every start of a run computes alike from the grids: (grids, pixel table,
    overlap (K, K), hull areas, suggested reference, table weights, suspects (K, P) or
    None). Read-only: each run copies what it changes."""
    grids = _grids_of(matches, opts.exclude)
    if len(grids) < 3:
        raise CalibrationError(f"generic calibration needs at least 3 grids, got {len(grids)}")
    table = build_pixel_table(grids, mode=opts.pixel_mode)
    overlap = overlap_matrix(table.seen)
    areas = hull_areas(grids)
    return (grids, table, overlap, areas, suggest_reference(overlap, areas),
            _table_weights(table, matches), suspects(table, grids) if opts.robust else None)


def _prepare(matches: MatchSet, kind: str, opts: ChainOptions, progress, cancel,
             memo: dict | None = None):
    """Steps 1–2 and the checks of the options → (ChainState, grids, reference index,
    overlap (K, K), flip set (grid indices), image size); memo: keeps :func:`_inputs`
    for the next start of the same calibration."""
    if kind not in KINDS:
        raise CalibrationError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    size = opts.image_size if opts.image_size is not None else matches.image_size
    if size is None:
        raise CalibrationError("image_size is unknown: give it or set it on the match set")
    memo = {} if memo is None else memo
    if "inputs" not in memo:
        memo["inputs"] = _inputs(matches, opts)
    grids, table, overlap, areas, suggested, weights, suspect = memo["inputs"]
    rep = Reporter(progress, cancel, total=len(grids) + 4)
    rep.step("pixel table")
    ids = [str(i) for i in table.image_ids]
    if opts.reference is None:
        ref = suggested
    elif str(opts.reference) not in ids:
        raise CalibrationError(f"reference grid {opts.reference!r} is not among the "
                               "calibrated images")
    else:
        ref = ids.index(str(opts.reference))
    ch = ChainState(table, kind, table.planar, opts.robust, rep)
    ch.obs_weight = weights.copy()
    ch.notes.update(reference=ids[ref], suggested_reference=ids[suggested], overlap=overlap,
                    overlap_ids=tuple(ids), areas_px2=areas, planar=table.planar,
                    requested_kind=kind, mirror=bool(opts.mirror),
                    pixel_mode="interpolate" if table.interpolated.any() else "exact")
    flip_set = side_flip_set(ch, ref, opts.flips, opts.mirror, matches.ids())
    if opts.robust:            # wrong matches kept out of the linear start (judged again later)
        ch.drop = suspect.copy()
        ch.notes["n_suspects"] = int(ch.drop.sum())
    excluded = tuple(sorted(set(opts.exclude)))
    if excluded:
        ch.log_note("remove", excluded, f"excluded by the user: {', '.join(excluded)}")
    return ch, grids, ref, overlap, flip_set, size


def _run(matches: MatchSet, kind: str, start: str, opts: ChainOptions, progress, cancel,
         warm: Calibration | None = None, memo: dict | None = None) -> Calibration:
    """One run of the pipeline from ``start``: "linear" (the kind's own linear solution,
    with the §5.6 fallback when it is ill-conditioned), "central" (the §5.6 pipeline),
    "central-init" (central initialisation, then the chaining with ``kind`` rays),
    "pushbroom" (every grid posed at once) or "warm" (the poses of ``warm``); memo: see
    :func:`_prepare`."""
    t_start = time.perf_counter()
    ch, grids, ref, overlap, flip_set, size = _prepare(matches, kind, opts, progress, cancel,
                                                       memo)
    rep, K = ch.rep, len(grids)
    if start == "warm":             # a fold of a cross-validation: start from the full fit
        chain_kind = warm_start(ch, warm, ref, kind)
        ch.log_step("init", ch.posed, "warm start from the poses of a calibration on more data")
    elif start == "pushbroom":
        chain_kind = pushbroom_start(ch, grids, ref, kind)
        ch.log_step("init", ch.posed, ch.notes["init_method"])
    else:
        view = ch.table_view()
        upp = units_per_pixel(grids)
        ch.notes["units_per_px"] = upp
        group, lin, chain_kind = linear_start(ch, view, kind, start, ref, overlap, upp)
        chain_kind = seed_chain(ch, group, lin, kind, start, chain_kind, flip_set, opts.bundle)
        rep.total = rep.done + 1 + (K - len(group)) + 3
        rep.step("initialisation")
        grow_chain(ch, view, grids, flip_set, opts.bundle)
    if chain_kind != kind:          # the §5.6 pipeline: the requested kind from here on
        switch_kind(ch, kind)
        ch.log_step("bundle", [], f"centre constraint dropped: rays refit as {kind} lines")
    rep.step("chaining")
    n_params = n_res = None
    if opts.bundle:
        sol, _ = final_bundle(ch, opts.robust)
        n_params, n_res = sol.n_params, sol.n_residuals
    rep.step("bundle adjustment")
    if ch.flipped:
        ch.warnings.append("side forced by the user for grid(s) " + ", ".join(ch.flipped)
                           + ": their points are on the other half-ray of the automatic choice")
    if opts.mirror:
        apply_mirror(ch)
    cal = assemble(ch, matches, size, t_start, n_params, n_res)
    rep.done = rep.total - 1
    rep.step("residuals")
    return cal


def bundle_problem(cal: Calibration, matches: MatchSet, weights: bool = True):
    """The final bundle-adjustment problem of a generic calibration, rebuilt for analysis.

    Observations are the used (inlier) observations whose pixel is a calibrated pixel of
    ``cal.model``; the state is the model's rays and the calibration's poses (reference
    grid first, fixed). weights: reprojection weights (residuals in pixels).
    Returns (RayProblem, RayState, ray_pixels (n_rays, 2)), ready for
    :func:`core.calib.bundle.jacobian` / :func:`core.calib.bundle.covariance`.
    """
    m = cal.model
    index = {tuple(p): i for i, p in enumerate(np.round(np.asarray(m.pixels), 6))}
    ri, gi, Q = [], [], []
    for slot, iid in enumerate(cal.image_ids):
        im = matches[iid]
        r = np.array([index.get(tuple(p), -1) for p in np.round(im.pixels, 6)], np.int64)
        ok = (r >= 0) & np.asarray(cal.used.get(iid, im.active_mask), bool)
        ri.append(r[ok])
        gi.append(np.full(int(ok.sum()), slot))
        Q.append(im.points[ok])
    kind = m.kind
    prob = RayProblem.build(kind, np.concatenate(ri), np.concatenate(gi), np.concatenate(Q),
                            len(m.pixels), len(cal.image_ids), 0)
    st = RayState(kind, np.asarray(m.origins, float), np.asarray(m.directions, float),
                  np.asarray(cal.R, float), np.asarray(cal.t, float),
                  center=None if m.center is None else np.asarray(m.center, float),
                  axis_point=None if m.axis_point is None else np.asarray(m.axis_point, float),
                  axis_dir=None if m.axis_dir is None else np.asarray(m.axis_dir, float))
    if weights:
        prob = prob.with_weights(reprojection_weights(prob, st, np.asarray(m.pixels, float)))
    return prob, st, np.asarray(m.pixels, float)
