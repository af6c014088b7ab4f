"""Generic RANSAC / LO-RANSAC (used around the linear solvers and pose estimation).

Synopsis::

    model, inliers = ransac(n, sample_size, fit, residuals, threshold, seed=0)

``fit(indices) -> model`` may raise a RaycalError or a LinAlgError (a degenerate
sample: skipped);
``residuals(model) -> (n,)`` distances in the threshold's units. Each new best
model is locally optimised (LO): refitted on its inliers until the inlier set
stops growing. The number of iterations adapts to the inlier ratio.
"""
from __future__ import annotations

import numpy as np

from core.calib import linear_axial, linear_central, linear_noncentral
from core.calib.degeneracy import DegenerateConfiguration
from core.calib.linear_base import pixel_residuals
from core.errors import RaycalError


def ransac(n: int, sample_size: int, fit, residuals, threshold: float, seed: int = 0,
           max_iters: int = 1000, confidence: float = 0.999, min_inliers: int | None = None,
           lo_rounds: int = 3):
    """Best model and inlier mask (n,) bool over n data items.

    sample_size: items per minimal sample; threshold: inlier residual bound;
    min_inliers: least acceptable consensus (default sample_size + 1). Models are
    scored by the truncated quadratic (MSAC) Σ min(r², threshold²), so that among
    models with similar consensus the more accurate one wins.
    Raises DegenerateConfiguration when n < sample_size or no model reaches min_inliers.
    """
    if n < sample_size:
        raise DegenerateConfiguration(f"RANSAC: {n} items, at least {sample_size} needed")
    rng = np.random.default_rng(seed)
    need = sample_size + 1 if min_inliers is None else min_inliers
    th2 = threshold ** 2

    def evaluate(model):
        r = residuals(model)
        r = np.where(np.isfinite(r), r, np.inf)
        return float(np.sum(np.minimum(r ** 2, th2))), r < threshold

    best, best_inl, best_cost = None, None, np.inf
    it, iters = 0, max_iters
    while it < iters:
        it += 1
        idx = rng.choice(n, sample_size, replace=False)
        try:
            model = fit(idx)
            cost, inl = evaluate(model)
        except (RaycalError, np.linalg.LinAlgError):
            continue
        if cost >= best_cost:
            continue
        for _ in range(lo_rounds):                         # local optimisation
            if inl.sum() <= sample_size:
                break
            try:
                m2 = fit(np.flatnonzero(inl))
                c2, inl2 = evaluate(m2)
            except (RaycalError, np.linalg.LinAlgError):
                break
            if c2 >= cost:
                break
            model, cost, inl = m2, c2, inl2
        best, best_inl, best_cost = model, inl, cost
        w = inl.sum() / n
        if w >= 1:
            break
        denom = np.log1p(-(w ** sample_size))
        if denom < 0:
            est = np.log(1 - confidence) / denom
            iters = min(iters, max(int(np.ceil(min(est, max_iters))), 1))
    if best is None or best_inl.sum() < need:
        raise DegenerateConfiguration(
            f"RANSAC: no model with at least {need} inliers "
            f"(best {0 if best_inl is None else int(best_inl.sum())} of {n})")
    return best, best_inl


# solver name → (number of grids, default minimal sample of pixels)
LINEAR_SAMPLES = {"noncentral_planar": (3, 15), "noncentral_3d": (3, 32),
                  "axial_planar": (3, 12), "axial_3d": (3, 18), "central_3d": (2, 12),
                  "central_planar": (0, 0)}


def linear_residuals(result, Qs) -> np.ndarray:
    """Per-pixel ray–point distance (P,) (target units) of grids Qs (each (P,3)) under a
    LinearResult: the largest distance of a pixel's posed points from its fitted ray;
    NaN where a pixel is not seen by every posed grid."""
    posed = np.isfinite(result.t).all(1)
    Qp = [np.asarray(Q, float) for Q, ok in zip(Qs, posed) if ok]
    rows = np.isfinite(np.stack(Qp)).all(axis=(0, 2))
    out = np.full(len(Qp[0]), np.nan)
    axis = None if result.axis_point is None else (result.axis_point, result.axis_dir)
    out[rows] = pixel_residuals(result.kind, [Q[rows] for Q in Qp], result.R[posed],
                                result.t[posed], result.center, axis)
    return out


def linear_ransac(method: str, Qs, threshold: float, seed: int = 0, sample_size: int | None = None,
                  max_iters: int = 300, confidence: float = 0.999):
    """A linear solver inside LO-RANSAC over pixels (docs/algorithms.md §4.5), ray–point scored.

    method: "noncentral_planar", "noncentral_3d", "axial_planar", "axial_3d",
    "central_3d" or "central_planar"; Qs: the grids' target coordinates (each (P,3),
    the same pixels, NaN where unseen); threshold: inlier ray–point distance
    (target units); sample_size: pixels per sample (default: 12 for axial planar as
    in the thesis, a few more than the minimum otherwise). central_planar uses
    RANSAC homographies (threshold in grid-0 target units) instead.
    Returns (LinearResult refitted on the inliers, inliers (P,) bool).
    """
    solvers = {"noncentral_planar": linear_noncentral.noncentral_planar,
               "noncentral_3d": linear_noncentral.noncentral_3d,
               "axial_planar": linear_axial.axial_planar, "axial_3d": linear_axial.axial_3d,
               "central_3d": linear_central.central_3d}
    Qs = [np.asarray(Q, float) for Q in Qs]
    if method == "central_planar":
        res = linear_central.central_planar(Qs, threshold=threshold)
        r = linear_residuals(res, Qs)
        return res, np.isfinite(r) & (r < threshold)
    if method not in solvers:
        raise ValueError(f"unknown linear solver {method!r}")
    ng, m = LINEAR_SAMPLES[method]
    if len(Qs) != ng:
        raise ValueError(f"{method} takes {ng} grids, {len(Qs)} given")
    m = sample_size or m
    rows = np.flatnonzero(np.isfinite(np.stack(Qs)).all(axis=(0, 2)))
    sub = [Q[rows] for Q in Qs]
    solve = solvers[method]

    def fit(idx):
        return solve(*[Q[idx] for Q in sub])

    model, inl = ransac(len(rows), m, fit, lambda res: linear_residuals(res, sub), threshold,
                        seed=seed, max_iters=max_iters, confidence=confidence)
    inliers = np.zeros(len(Qs[0]), bool)
    inliers[rows[inl]] = True
    return model, inliers
