"""The starts of a generic calibration: the first poses and rays the chain grows from.

* **linear** (docs/algorithms.md §5.1): central — the plane-based multi-grid solution over the
  reference grid and the grids overlapping it most (4–5 grids, as in the thesis);
  axial / non-central — the best-conditioned triple (the reference and the pair,
  among the most overlapping grids, whose linear system has the clearest singular-value
  gap), polished by a ray–point bundle adjustment on its own grids. An ill-conditioned
  or poorly fitting axial / non-central start (nullity > 1, no gap, ray–point RMS above
  ``POOR_INIT_PX``) falls back to the central one (docs/algorithms.md §5.6).
* **pushbroom** (:mod:`core.calib.pushbroom`): every grid posed at once by the
  plane-based linear pushbroom, whose rays meet two lines.
* **warm**: the poses of a calibration of the same kind on more grids (a
  cross-validation fold's full-data fit), re-expressed in the reference grid's frame.

Each start sets the :class:`core.calib.chain_state.ChainState` — poses ``R`` (K, 3, 3),
``t`` (K, 3) of its grids in the reference grid's frame (X = R Q + t), the centre (3,)
or axis, and the rays refit from them — and notes its figures (``init_method``,
``singular_values``, ``verdict`` …) in ``ch.notes``.

Synopsis::

    group, lin, chain_kind = linear_start(ch, view, kind, "linear", ref, overlap, upp)
    chain_kind = pushbroom_start(ch, grids, ref, kind)
    chain_kind = warm_start(ch, cal_on_more_grids, ref, kind)
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from core.calib.bundle import BundleError
from core.calib.chain_state import ChainState, ray_point_rms_per_grid
from core.calib.degeneracy import DegenerateConfiguration
from core.calib.errors import CalibrationError
from core.calib.linear_axial import axial_3d, axial_planar
from core.calib.linear_central import central_3d, central_planar
from core.calib.linear_noncentral import noncentral_3d, noncentral_planar
from core.calib.overlap import MIN_COMMON
from core.calib.pushbroom import calibrate_pushbroom
from core.calib.result import Calibration
from core.calib.sides import mirror_state

MAX_INIT_GRIDS = 5         # central multi-grid initialisation (thesis: 4–5 images)
TRIPLE_CANDIDATES = 4      # most-overlapping grids tried for the axial / non-central triple
GAP_ILL = 0.2              # smallest / second-smallest singular value above this: no gap
POOR_INIT_PX = 5.0         # a non-central / axial start fitting worse than this falls back
SOLVERS = {("central", True): central_planar, ("central", False): central_3d,
           ("axial", True): axial_planar, ("axial", False): axial_3d,
           ("noncentral", True): noncentral_planar, ("noncentral", False): noncentral_3d}


# --- the linear systems -------------------------------------------------------------------
def gap(s: np.ndarray) -> float:
    """Smallest / second-smallest singular value (1 when undefined)."""
    s = np.asarray(s, float)
    return float(s[-1] / s[-2]) if len(s) >= 2 and s[-2] > 0 else 1.0


def _ill_conditioned(res) -> bool:
    return res.nullity > 1 or gap(res.singular_values) > GAP_ILL


def _central_group(overlap, ref, candidates) -> list[int]:
    """Reference + up to MAX_INIT_GRIDS-1 grids overlapping it most (≥ MIN_COMMON pixels)."""
    order = sorted((j for j in candidates if overlap[ref, j] >= MIN_COMMON),
                   key=lambda j: -overlap[ref, j])
    return [ref] + order[:MAX_INIT_GRIDS - 1]


def _keep_posed(res, ok):
    """LinearResult restricted to the grids it posed."""
    return replace(res, R=res.R[ok], t=res.t[ok])


def _init_central(table, planar, ref, overlap, candidates, threshold):
    group = _central_group(overlap, ref, candidates)
    need = 3 if planar else 2
    if len(group) < need:
        raise CalibrationError(
            f"central initialisation needs {need} grids sharing at least {MIN_COMMON} "
            f"pixels with the reference grid {table.image_ids[ref]}; found {len(group)}")
    solver = SOLVERS["central", planar]
    if planar:
        res = solver([table.Q[k] for k in group], threshold=threshold)
    else:
        group = group[:2]
        res = solver(table.Q[group[0]], table.Q[group[1]])
    ok = np.isfinite(res.t).all(axis=1)
    group = [k for k, g in zip(group, ok) if g]
    return group, _keep_posed(res, ok), {"init_grids": tuple(str(table.image_ids[k]) for k in group)}


def _init_triple(table, kind, planar, ref, overlap, candidates):
    solver = SOLVERS[kind, planar]
    top = sorted((j for j in candidates if overlap[ref, j] >= MIN_COMMON),
                 key=lambda j: -overlap[ref, j])[:TRIPLE_CANDIDATES]
    best, errors = None, []
    for a in range(len(top)):
        for b in range(a + 1, len(top)):
            g = [ref, top[a], top[b]]
            if len(table.common(g)) < MIN_COMMON:
                continue
            try:
                res = solver(*[table.Q[k] for k in g])
            except DegenerateConfiguration as e:
                errors.append(str(e))
                continue
            score = (res.nullity, gap(res.singular_values))
            if best is None or score < best[0]:
                best = (score, g, res)
    if best is None:
        reason = errors[0] if errors else (
            f"no two grids share {MIN_COMMON} pixels with the reference grid "
            f"{table.image_ids[ref]} and with each other")
        raise DegenerateConfiguration(f"{kind} initialisation: {reason}")
    _, g, res = best
    return g, res, {"init_grids": tuple(str(table.image_ids[k]) for k in g),
                    "init_gap": gap(res.singular_values)}


def _try_init(ch: ChainState, table, kind, ref, overlap, candidates, threshold):
    """Linear initialisation → (group, LinearResult, ill_conditioned), or None when it is
    degenerate for a non-central or axial request; the caller falls back to central
    when it is None or ill-conditioned (and back to the ill-conditioned one when the
    central initialisation fails too)."""
    try:
        if kind == "central":
            group, res, extra = _init_central(table, ch.planar, ref, overlap, candidates,
                                              threshold)
        else:
            group, res, extra = _init_triple(table, kind, ch.planar, ref, overlap, candidates)
    except DegenerateConfiguration as e:
        if kind == "central":
            raise
        ch.warnings.append(f"{kind} linear initialisation failed ({e}); using the central "
                           f"initialisation and pose chaining, then the {kind} bundle adjustment")
        ch.notes["init_error"] = str(e)
        return None
    ch.notes.update(extra)
    if kind != "central" and _ill_conditioned(res):
        ch.notes["linear_singular_values"] = np.asarray(res.singular_values, float)
        ch.notes["linear_nullity"] = int(res.nullity)
        ch.warnings.append(
            f"the {kind} linear system is ill-conditioned (nullity {res.nullity}, smallest/"
            f"second singular value {gap(res.singular_values):.2g}): data look central or "
            f"nearly central; using central initialisation and chaining, then {kind} "
            "bundle adjustment (docs/algorithms.md §5.6)")
        ch.notes["verdict"] = "near-central"
        return group, res, True
    if kind != "central":
        ch.notes["verdict"] = kind
    return group, res, False


# --- setting the chain to a linear start ------------------------------------------------
def set_start(ch: ChainState, group, lin, chain_kind):
    """Set the chain to a linear initialisation: poses of its grids, centre / axis, rays."""
    ch.kind = chain_kind
    ch.R[:] = np.nan
    ch.t[:] = np.nan
    for slot, k in enumerate(group):
        ch.R[k], ch.t[k] = lin.R[slot], lin.t[slot]
    ch.posed = list(group)
    ch.center = None if lin.center is None else np.asarray(lin.center, float)
    ch.axis = None
    if lin.axis_point is not None:
        ch.axis = (np.asarray(lin.axis_point, float), np.asarray(lin.axis_dir, float))
    ch.refit_rays()


def _polish(ch: ChainState):
    """Ray–point bundle adjustment of the initial grids alone, before their fit is judged:
    a noisy axial / non-central linear start is often biased but inside the basin."""
    try:
        ch.bundle(max_nfev=30)
    except BundleError:
        return
    ch.refit_rays()


def _init_rms_px(ch: ChainState, upp) -> float:
    """Largest per-grid ray–point RMS of the initial grids, in pixel equivalents."""
    rms = ray_point_rms_per_grid(ch.table, ch.R, ch.t, ch.origins, ch.directions,
                                 ch.posed, ch.seen())
    worst = max((v for v in rms.values() if np.isfinite(v)), default=np.inf)
    return float(worst / upp) if np.isfinite(upp) and upp > 0 else float(worst)


def linear_start(ch: ChainState, view, kind: str, start: str, ref: int, overlap, upp: float):
    """The linear start of ``kind`` ("linear") or the central one ("central",
    "central-init"), with the §5.6 fallbacks; the chain is set to it.

    view: the pixel table without the suspect observations; upp: target units per pixel
    (RANSAC threshold of the central start: 3 px). Returns (group (grid indices),
    LinearResult, chain_kind — the kind of the rays the chain grows with)."""
    K = len(ch.table.image_ids)
    candidates = [k for k in range(K) if k != ref]
    threshold = 3.0 * upp if ch.robust and np.isfinite(upp) else None
    n_steps = len(ch.steps)
    chain_kind, init, ill = kind, None, None
    if start == "linear":
        init = _try_init(ch, view, kind, ref, overlap, candidates, threshold)
        if init is not None and init[2]:
            init, ill = None, init
    if init is None:
        chain_kind = "central"
        try:
            init = _try_init(ch, view, "central", ref, overlap, candidates, threshold)
        except (CalibrationError, DegenerateConfiguration) as e:
            if ill is None:
                raise
            ch.warnings.append(f"the central initialisation failed too ({e}): using the "
                               f"ill-conditioned {kind} linear start")
            init, chain_kind = ill, kind
            ch.notes["verdict"] = kind
    group, lin, _ = init
    set_start(ch, group, lin, chain_kind)
    if chain_kind != "central":
        _polish(ch)
    poor = _init_rms_px(ch, upp)
    if chain_kind != "central" and poor > POOR_INIT_PX:
        ch.warnings.append(
            f"the {kind} linear initialisation fits its grids poorly (ray–point RMS "
            f"≈ {poor:.3g} px): outliers or near-degenerate data; using the central "
            f"initialisation and chaining, then {kind} bundle adjustment "
            "(docs/algorithms.md §5.6)")
        group, lin, _ = _try_init(ch, view, "central", ref, overlap, candidates, threshold)
        chain_kind = "central"
        del ch.steps[n_steps:]
        set_start(ch, group, lin, chain_kind)
    _note_linear(ch, kind, chain_kind, lin)
    return group, lin, chain_kind


def _note_linear(ch: ChainState, kind, chain_kind, lin):
    """The start's figures into ``ch.notes``, its warnings into ``ch.warnings``."""
    ch.notes["pipeline"] = ("linear " + kind) if chain_kind == kind else \
        f"central init → central chaining → {kind} bundle adjustment (docs/algorithms.md §5.6)"
    ch.notes["singular_values"] = np.asarray(lin.singular_values, float)
    ch.notes["nullity"] = int(lin.nullity)
    ch.notes["init_method"] = lin.method
    if kind != "central":   # judged after the polish / the final BA: the linear fit's is moot
        lin_warnings = [w for w in lin.warnings if "model poorly" not in w]
    else:
        lin_warnings = list(lin.warnings)
    ch.warnings += [w for w in lin_warnings if w not in ch.warnings]


# --- the other starts ---------------------------------------------------------------------
def warm_start(ch: ChainState, warm: Calibration, ref: int, kind: str) -> str:
    """Set the chain to the poses of ``warm`` (a calibration of ``kind`` on a superset
    of the grids), re-expressed in the frame of the reference grid ``ref``; rays refit.
    Returns the chain kind. Raises CalibrationError when ``warm`` does not fit."""
    if warm.kind != kind:
        raise CalibrationError(f"warm start: a {warm.kind} calibration cannot start a {kind} one")
    ids = ch.ids
    pose = {str(i): (R, t) for i, R, t in zip(warm.image_ids, warm.R, warm.t)}
    if ids[ref] not in pose or sum(i in pose for i in ids) < 3:
        raise CalibrationError("warm start: the calibration does not pose the reference "
                               "grid and two others")
    Rr, tr = pose[ids[ref]]
    ch.posed = [ref] + [k for k in range(len(ids)) if k != ref and ids[k] in pose]
    for k in ch.posed:
        R, t = pose[ids[k]]
        ch.R[k], ch.t[k] = Rr.T @ R, Rr.T @ (t - tr)
    ch.kind = kind
    m = warm.model
    if kind == "central":
        ch.center = Rr.T @ (np.asarray(m.center, float) - tr)
    if kind == "axial":
        ch.axis = (Rr.T @ (np.asarray(m.axis_point, float) - tr), Rr.T @ np.asarray(m.axis_dir, float))
    ch.refit_rays()
    ch.notes["pipeline"] = f"warm start → {kind} bundle adjustment"
    return kind


def pushbroom_start(ch: ChainState, grids, ref: int, kind: str) -> str:
    """Pose every grid by the plane-based linear pushbroom (:mod:`core.calib.pushbroom`),
    in the reference grid's frame with the camera on its +z side; the axis is the
    trajectory; rays refit as ``kind`` lines. Returns the chain kind. Raises
    CalibrationError when the data are not a linear pushbroom."""
    if kind == "central":
        raise CalibrationError("a linear pushbroom has no centre: calibrate it as axial")
    try:
        pb = calibrate_pushbroom(grids)
    except DegenerateConfiguration as e:
        raise CalibrationError(str(e)) from None
    Rr, tr = pb.R[ref], pb.t[ref]
    ch.R[:] = np.einsum("ji,kjl->kil", Rr, pb.R)
    ch.t[:] = (pb.t - tr) @ Rr
    ch.posed = list(range(len(grids)))
    track = np.concatenate([px[:, pb.track] for _, px, _ in grids])
    ch.axis = (-tr @ Rr, pb.axis_dir @ Rr)
    ch.center = None
    ch.kind = kind
    if (float(np.median(track)) * pb.velocity - tr) @ Rr[:, 2] < 0:
        mirror_state(ch)             # the camera (mid-track) on the +z side of the reference
    if kind != "axial":
        ch.axis = None
    ch.refit_rays()
    ch.notes.update(init_method=(f"linear pushbroom on {len(grids)} grids (track along "
                                 f"{'uv'[pb.track]}, fy {pb.fy:.4g} px, cy {pb.cy:.4g} px, "
                                 f"fit {pb.spread_px:.3g} px)"),
                    pushbroom={"track": "uv"[pb.track], "fy": pb.fy, "cy": pb.cy,
                               "velocity": pb.velocity.tolist(), "spread_px": pb.spread_px},
                    verdict=kind,
                    pipeline=f"linear pushbroom start → {kind} bundle adjustment")
    return kind
