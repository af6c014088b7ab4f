"""The finish of a generic calibration: final bundle adjustment, outliers, the result.

Final bundle adjustment (docs/algorithms.md §5.5, :mod:`core.calib.bundle`): a ray–point BA over
all posed grids, cost Σ ‖(I − d dᵀ)(R_k Q + t_k − o)‖² (target units), then the
reprojection-weighted BA, whose residuals are first-order pixel errors. With
``robust``, each round solves with a soft-L1 loss (scale 2σ̂), re-judges every
observation, the removed ones included, against the new solution by its studentized
length (:func:`studentized`) and sets the outliers to those beyond THRESHOLD_K·σ̂
(σ̂ from the inliers' lengths, :func:`core.calib.outliers.robust_sigma`), so a wrongly
removed observation comes back; it stops when the set no longer changes (at most 4
rounds). The last solve always uses the plain quadratic loss.

Assembly: the chain's rays become a :class:`core.models.GenericModel` (pixels (n, 2),
origins, directions (n, 3) in the reference grid's frame "grid:0"), every observation
of every posed image gets its ray–point distance and its reprojection residual (one
projection search for all), the trust warnings (docs/algorithms.md §10.4) are added, and the
:class:`core.calib.result.Calibration` is returned with its
:class:`core.calib.record.ChainRecord`.

Synopsis::

    sol, prob = final_bundle(ch, robust=True)
    cal = assemble(ch, matches, size, t_start, sol.n_params, sol.n_residuals)
"""
from __future__ import annotations

import time

import numpy as np

from core.calib import diagnostics as dg
from core.calib.bundle import residuals
from core.calib.chain_state import ROUGH_FTOL, ChainState
from core.calib.determinacy import redundancy_warning
from core.calib.errors import CalibrationError
from core.calib.grow import robust_scale
from core.calib.outliers import THRESHOLD_K, robust_sigma
from core.calib.rays import posed_points
from core.calib.record import ChainRecord
from core.calib.result import Calibration
from core.models import GenericModel
from core.models.generic import search_project

MIN_OUTLIER_PX = 1e-3      # never call residuals below this an outlier (exact data)
POOR_FIT_PX = 1.0          # final reprojection RMS (inliers) above which the model kind fits poorly
LINEAR_FIT_NOTE = "model poorly"  # in the linear start's fit warning (core.calib.linear_base)
RAY_DOF = {"central": 2, "axial": 3, "noncentral": 4}


def studentized(e: np.ndarray, pixel: np.ndarray, inlier: np.ndarray, kind: str) -> np.ndarray:
    """Studentized residual lengths (M,): a ray fitted to few points pulls them in, so their
    raw residuals understate the noise and a fixed k·σ̂ threshold flagged clean points of
    non-central fits. With h = the ray's dof / (2 m), m the inlier observations of its
    pixel (``pixel`` (M,) indices), an inlier's length is divided by √(1 − h) and a dropped
    one's (judged against a ray fitted without it) by √(1 + h). An inlier whose ray has no
    redundancy (h ≥ 1: a non-central ray on two points) gets NaN: it cannot be judged."""
    m = np.bincount(pixel[inlier], minlength=int(pixel.max()) + 1 if len(pixel) else 0)[pixel]
    with np.errstate(divide="ignore", invalid="ignore"):
        h = RAY_DOF[kind] / (2.0 * m)
        return np.where(inlier, np.where(h < 1.0, e / np.sqrt(np.clip(1.0 - h, 1e-12, None)),
                                         np.nan), e / np.sqrt(1.0 + h))


def _judge_outliers(ch: ChainState) -> bool:
    """One robust round of the final bundle adjustment; True when the outlier set is
    unchanged (the rounds stop)."""
    p2, st2, _, _ = ch.problem(weights=True)
    s = robust_scale(p2, st2)
    ch.bundle(weights=True, loss="soft_l1", f_scale=max(2.0 * s, 1e-12), max_nfev=50)
    pa, sta, _, obs_all = ch.problem(weights=True, include_dropped=True)
    inl = ~ch.drop[obs_all[:, 0], obs_all[:, 1]]
    e = studentized(np.linalg.norm(residuals(pa, sta), axis=1), obs_all[:, 1], inl, ch.kind)
    s = robust_sigma(e[inl])
    bad = np.isfinite(e) & (e > max(THRESHOLD_K * s, MIN_OUTLIER_PX))
    new = ch.drop.copy()                 # observations without a ray stay out
    new[obs_all[:, 0], obs_all[:, 1]] = bad
    if np.array_equal(new, ch.drop):
        return True
    n_in, n_out = int((~new & ch.drop).sum()), int((new & ~ch.drop).sum())
    ch.drop = new
    ch.refit_rays()
    ch.leave_out_thin_grids()
    ch.log_step("outliers", [], f"{int(bad.sum())} observations beyond "
                f"{THRESHOLD_K:.2f}·σ̂ (σ̂ = {s:.3g} px): {n_out} removed, {n_in} restored")
    return False


def final_bundle(ch: ChainState, robust: bool):
    """Ray–point BA, then the reprojection-weighted BA (module docstring).
    Returns (BundleResult, RayProblem) of the last solve."""
    loss, fs = "linear", 1.0
    if robust:
        p0, st0, _, _ = ch.problem()
        s0 = robust_scale(p0, st0)
        if np.isfinite(s0) and s0 > 0:
            loss, fs = "soft_l1", 3.0 * s0
    ch.bundle(loss=loss, f_scale=fs, max_nfev=50, ftol=ROUGH_FTOL)
    ch.log_step("bundle", [], "ray–point bundle adjustment (all grids)")
    if robust:
        for _round in range(4):
            if _judge_outliers(ch):
                break
    for _round in range(2):
        sol, prob, rays, obs = ch.bundle(weights=True, max_nfev=50)
    e = np.linalg.norm(sol.residuals, axis=1)
    ch.log_step("bundle", [], f"reprojection-weighted bundle adjustment ({sol.nfev} evaluations)",
                reproj=float(np.sqrt(np.mean(e ** 2))))
    return sol, prob


# --- result assembly ---------------------------------------------------------------------------
def _model(ch: ChainState, size) -> GenericModel:
    has = ch.has_ray()
    if has.sum() < 3:
        raise CalibrationError(f"only {int(has.sum())} pixels received rays")
    kw = {}
    if ch.kind == "central":
        kw["center"] = ch.center
    if ch.kind == "axial":
        kw["axis_point"], kw["axis_dir"] = ch.axis
    return GenericModel(pixels=ch.table.pixels[has], origins=ch.origins[has],
                        directions=ch.directions[has], kind=ch.kind, image_size=tuple(size), **kw)


def _per_image(ch: ChainState, matches, model):
    """Per posed image: residuals_px (N, 2), ray_point (N,), outliers (N,), used (N,)
    over all its N matches (NaN / False where the pixel has no ray)."""
    has = ch.has_ray()
    pix_index = {tuple(p): i for i, p in enumerate(np.round(ch.table.pixels, 6))}
    ids = ch.ids
    residuals_px, ray_point, outliers, used = {}, {}, {}, {}
    todo = []                                   # (image id, rows, mapped points, pixels)
    for k in ch.posed:
        iid = ids[k]
        im = matches[iid]
        N = len(im)
        rp = np.full(N, np.nan)
        out = np.zeros(N, bool)
        p_idx = np.array([pix_index.get(tuple(q), -1) for q in np.round(im.pixels, 6)],
                         np.int64).reshape(-1)
        on = p_idx >= 0
        on[on] = has[p_idx[on]]                  # the observation's pixel has its own ray
        X = im.points @ ch.R[k].T + ch.t[k]
        if on.any():
            o = ch.origins[p_idx[on]]
            d = ch.directions[p_idx[on]]
            y = X[on] - o
            rp[on] = np.linalg.norm(y - np.einsum("ij,ij->i", y, d)[:, None] * d, axis=1)
            todo.append((iid, np.flatnonzero(on), X[on], im.pixels[on]))
        act = im.active_mask
        out[on] = ch.drop[k, p_idx[on]] & act[on]
        residuals_px[iid] = np.full((N, 2), np.nan)
        ray_point[iid] = rp
        outliers[iid] = out
        used[iid] = act & on & ~out
    if todo:                                    # one projection search for every image
        X = np.concatenate([t[2] for t in todo])
        px = np.concatenate([t[3] for t in todo])
        r = search_project(model.unproject, X, px, tol=1e-6) - px
        start = 0
        for iid, rows, _, _ in todo:
            residuals_px[iid][rows] = r[start:start + len(rows)]
            start += len(rows)
    return residuals_px, ray_point, outliers, used


def assemble(ch: ChainState, matches, size, t_start: float, n_params, n_res) -> Calibration:
    """The :class:`Calibration` of the finished chain (module docstring); n_params /
    n_res: size of the final bundle adjustment (None without one)."""
    model = _model(ch, size)
    residuals_px, ray_point, outliers, used = _per_image(ch, matches, model)
    if ch.kind != "central":
        single = int((ch.seen()[ch.posed].sum(axis=0) == 1).sum())
        if single:
            ch.warnings.append(f"{single} pixels are seen by a single grid: too few grid "
                               f"points per ray for the {ch.kind} model, they get no ray")
    ch.warnings = fit_warnings(ch.warnings, _inlier_rms(residuals_px, used, outliers), ch.kind)
    ch.warnings += _trust_warnings(ch)
    n_measured = 2 * sum(int(u.sum()) for u in used.values())
    few = None if n_params is None else redundancy_warning(n_measured, n_params,
                                                           f"{ch.kind} bundle adjustment")
    ch.warnings += [few] if few else []
    lost = sum(int((used[i] & ~np.isfinite(residuals_px[i]).all(axis=1)).sum()) for i in used)
    ids, order = ch.ids, list(ch.posed)
    record = ChainRecord(**ch.notes, n_not_projected=lost, n_rays=int(ch.has_ray().sum()),
                         n_params=n_params, n_residuals=n_res, flipped=tuple(ch.flipped),
                         chain_order=tuple(ids[k] for k in order), kind=ch.kind)
    return Calibration(
        model=model, frame="grid:0", image_ids=tuple(ids[k] for k in order),
        R=ch.R[order].copy(), t=ch.t[order].copy(), residuals_px=residuals_px,
        ray_point=ray_point, outliers=outliers, steps=tuple(ch.steps),
        warnings=tuple(dict.fromkeys(ch.warnings)), time_s=time.perf_counter() - t_start,
        record=record, used=used)


def _inlier_rms(residuals_px: dict, used: dict, outliers: dict) -> float:
    """Reprojection RMS (px) of the used, non-outlier observations with a residual."""
    e = [np.asarray(r, float)[np.asarray(used[i], bool) & ~np.asarray(outliers[i], bool)]
         for i, r in residuals_px.items()]
    e = np.concatenate(e) if e else np.zeros((0, 2))
    e = e[np.isfinite(e).all(axis=1)]
    return float(np.sqrt(np.mean(np.sum(e ** 2, axis=1)))) if len(e) else float("nan")


def fit_warnings(warnings: list[str], final_rms_px: float, kind: str) -> list[str]:
    """The linear start's "the data fit the … model poorly" warnings judged by the final fit.

    The linear start solves from a few grids without any bundle adjustment: its ray–point
    RMS above 1 % of the grid size says little once the final bundle adjustment fits.
    Rule: such a warning is kept only when the final reprojection RMS of the inliers is
    above POOR_FIT_PX (1 px), and then it says that RMS; otherwise it is dropped.
    """
    poor = not np.isfinite(final_rms_px) or final_rms_px > POOR_FIT_PX
    out = []
    for w in warnings:
        if LINEAR_FIT_NOTE not in w:
            out.append(w)
        elif poor:
            out.append(f"{w}; after the bundle adjustment the {kind} model still fits at "
                       f"{final_rms_px:.3g} px RMS (above {POOR_FIT_PX:g} px)")
    return out


def _trust_warnings(ch: ChainState) -> list[str]:
    """docs/algorithms.md §10.4 warnings 3, 4 and 11 on the final chain; the flagged pixels go to
    ``ch.notes`` (``fixed_line_pixels``, ``short_spread_pixels``, ``minimal_ray_pixels``)."""
    out, ids, px = [], ch.ids, ch.table.pixels
    if ch.planar and len(ch.posed) >= 2:
        pairs, fl = dg.fixed_line_pairs(ch.R[ch.posed], ch.t[ch.posed], ch.table.Q[ch.posed],
                                        [ids[k] for k in ch.posed])
        if pairs:
            names = ", ".join(f"{a}–{b}" for a, b in pairs[:3]) + (" …" if len(pairs) > 3 else "")
            out.append(f"grid pair(s) {names} differ by a rotation about a line in the grid "
                       f"plane: the {int(fl.sum())} pixels that see that line get no "
                       "constraint from them")
            ch.notes["fixed_line_pixels"] = px[fl]
    X = posed_points(ch.table_view(), ch.R, ch.t, ch.posed)
    short = dg.short_spread_rays(X, ch.origins, ch.directions)
    w = dg.spread_warning(short, int(ch.has_ray().sum()), ch.kind)
    if w:
        out.append(w)
        ch.notes["short_spread_pixels"] = px[short]
    minimal, w = dg.minimal_rays(np.isfinite(X).all(axis=-1).sum(axis=1), ch.kind)
    if w:
        out.append(w)
        ch.notes["minimal_ray_pixels"] = px[minimal]
    return out
