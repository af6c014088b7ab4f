"""Growing the chain (docs/algorithms.md §5.2–§5.3): pose the unused grids one by one on known rays.

Repeatedly, the unused grid with the most points on calibrated rays is posed against
them (generic pose, docs/algorithms.md §7.3, refined by the ray–point cost; LO-RANSAC with
``robust``, :func:`core.calib.pose.pose_grid`), then every ray is refit from all its
posed points (through the centre / meeting the axis / free line). A pixel gets a ray
as soon as it has 1 (central) or 2 (axial, non-central) posed points. A ray–point
bundle adjustment (:mod:`core.calib.bundle`) runs after the start and whenever the
chain has grown by ``CHAIN_BA_GROWTH`` since the last one; with ``robust`` it uses a
soft-L1 loss at 3 σ̂ of the current residuals.

Dropping the centre constraint (docs/algorithms.md §5.6 step 3, :func:`switch_kind`): the rays are
refit as free lines and, for an axial request, an axis is fitted to them
(:func:`core.calib.axis.fit_axis`) and the rays refit to meet it.

Frames: everything in the reference grid's frame (X = R Q + t), on the
:class:`core.calib.chain_state.ChainState`.

Synopsis::

    chain_kind = seed_chain(ch, group, lin, kind, start, chain_kind, flip_set, bundle=True)
    grow_chain(ch, view, grids, flip_set, bundle=True)
"""
from __future__ import annotations

import numpy as np

from core.calib.axis import fit_axis
from core.calib.bundle import BundleError, residuals
from core.calib.chain_state import ROUGH_FTOL, ChainState
from core.calib.errors import CalibrationError
from core.calib.outliers import robust_sigma
from core.calib.overlap import units_per_pixel
from core.calib.pose import pose_grid
from core.calib.rays import closest_point_to_lines
from core.calib.result import ChainStep
from core.calib.sides import flip_sides, on_automatic_side
from core.errors import RaycalError

MIN_POSE = {True: 8, False: 12}   # points on known rays needed to pose a planar / 3D grid
CHAIN_BA_GROWTH = 1.5      # bundle-adjust again once the chain has grown by this factor


def robust_scale(prob, st) -> float:
    """Robust per-coordinate scale of the current (weighted) residuals."""
    return robust_sigma(np.linalg.norm(residuals(prob, st), axis=1))


def chain_bundle(ch: ChainState):
    """Ray–point bundle adjustment of the posed grids during the chain (skipped, with a
    step saying why, when it cannot run)."""
    if len(ch.posed) < 2:
        return
    loss, fs = "linear", 1.0
    prob, st, _, _ = ch.problem()
    try:
        if ch.robust:
            s = robust_scale(prob, st)
            if np.isfinite(s) and s > 0:
                loss, fs = "soft_l1", 3.0 * s
        sol, _, _, _ = ch.bundle(loss=loss, f_scale=fs, max_nfev=30, ftol=ROUGH_FTOL)
    except BundleError as e:
        ch.steps.append(ChainStep(len(ch.steps), "bundle", (), tuple(ch.ids[k] for k in ch.posed),
                                  {}, None, 0, f"bundle adjustment skipped: {e}"))
        return
    ch.refit_rays()
    ch.last_ba_size = len(ch.posed)
    ch.log_step("bundle", [], f"ray–point bundle adjustment on {len(ch.posed)} grids "
                f"({sol.nfev} evaluations)")


def switch_kind(ch: ChainState, kind: str):
    """Drop the centre constraint (algorithms.md §5.6 step 3): lines refit, axis fit if axial."""
    ch.kind = "noncentral"
    ch.center = None
    ch.refit_rays("noncentral")
    has = ch.has_ray()
    if kind == "axial":
        ch.axis = fit_axis(ch.origins[has], ch.directions[has])
        ch.kind = "axial"
        ch.refit_rays("axial")
    elif np.all(np.isfinite(closest_point_to_lines(ch.origins[has], ch.directions[has]))):
        ch.refit_rays("noncentral")


def seed_chain(ch: ChainState, group, lin, kind: str, start: str, chain_kind: str, flip_set,
               bundle: bool) -> str:
    """The chain's first step on a linear start (``group``, LinearResult ``lin``): the
    user's side flips of its grids, a bundle adjustment, and for the "central-init"
    start the centre constraint dropped. Returns the kind the chain grows with."""
    if flip_set and chain_kind != "central":
        raise CalibrationError(f"side flips apply to the central chaining; the {kind} linear "
                               "initialisation has no per-grid side ambiguity")
    flipped = flip_sides(ch, [k for k in group if k in flip_set], log=True)
    if flipped:
        ch.refit_rays()
    ch.log_step("init", group, f"{lin.method} on {len(group)} grids "
                f"({len(ch.table.common(group))} common pixels)" + flipped)
    if bundle:
        chain_bundle(ch)
    if start == "central-init" and chain_kind == "central":
        switch_kind(ch, kind)      # chain against the requested kind's rays from here on
        ch.notes["pipeline"] = f"central init → {kind} chaining → {kind} bundle adjustment"
        ch.log_step("bundle", [], f"centre constraint dropped after the initial grids: "
                    f"rays refit as {kind} lines")
        if bundle:
            chain_bundle(ch)
        return kind
    return chain_kind


def _pose_threshold(grid, robust):
    """RANSAC inlier distance for posing a grid: 3 px at the grid's own scale."""
    if not robust:
        return None
    upp = units_per_pixel([grid])
    return 3.0 * upp if np.isfinite(upp) and upp > 0 else None


def _next_grid(ch: ChainState, unposable: dict):
    """(grid index, number of its points on rays) to pose next, or None when every
    grid is posed or too few points of the remaining ones lie on rays (they are then
    added to ``unposable`` with the reason)."""
    has = ch.has_ray()
    left = [k for k in range(len(ch.ids)) if k not in ch.posed and k not in unposable]
    if not left:
        return None
    seen = ch.seen()
    counts = np.array([(seen[k] & has).sum() for k in left])
    j = int(np.argmax(counts))
    if counts[j] < MIN_POSE[ch.planar]:
        for kk, nn in zip(left, counts):
            unposable[kk] = (f"grid {ch.ids[kk]} not posed: only {int(nn)} of its points "
                             f"lie on calibrated rays (at least {MIN_POSE[ch.planar]} needed)")
        return None
    return left[j], int(counts[j])


def grow_chain(ch: ChainState, view, grids, flip_set, bundle: bool):
    """Pose every remaining grid that can be posed (module docstring); view: the pixel
    table without the suspect observations; grids: the K (image_id, pixels, points)."""
    unposable: dict[int, str] = {}
    while True:
        ch.rep.check()
        nxt = _next_grid(ch, unposable)
        if nxt is None:
            break
        k, n = nxt
        p = np.flatnonzero(ch.seen()[k] & ch.has_ray())
        threshold = _pose_threshold(grids[k], ch.robust)
        try:
            ch.R[k], ch.t[k] = pose_grid(ch.origins[p], ch.directions[p], view.Q[k, p], ch.kind,
                                         policy="plain" if threshold is None else "ransac",
                                         threshold=threshold)
        except (RaycalError, np.linalg.LinAlgError) as e:
            unposable[k] = f"grid {ch.ids[k]} not posed: {e}"
            continue
        ch.posed.append(k)
        flipped = ""
        if flip_set:                  # the pose follows the rays, which flips may have turned
            if not on_automatic_side(ch, k, flip_set):
                flip_sides(ch, [k])
            flipped = flip_sides(ch, [k] if k in flip_set else [], log=True)
        ch.refit_rays()
        ch.log_step("add", [k], f"posed on {n} known rays" + flipped)
        ch.rep.step(f"grid {ch.ids[k]}")
        if bundle and len(ch.posed) >= CHAIN_BA_GROWTH * ch.last_ba_size:
            chain_bundle(ch)
    for k, why in unposable.items():
        ch.log_note("remove", (ch.ids[k],), why)
    ch.warnings += list(unposable.values())
