"""Outlier observations after bundle adjustment: detect them, write the flags back.

A wrong match (a corner assigned to the wrong target point, a reflection, a
mis-decoded stripe) shows up after a robust bundle adjustment as an observation whose
reprojection residual is far outside the noise. The noise scale is estimated robustly
from the residual lengths themselves: for isotropic Gaussian image noise of σ per
coordinate the length ‖e‖ is Rayleigh distributed with median σ·√(2 ln 2), so
``σ̂ = median‖e‖ / √(2 ln 2)`` is unaffected by a minority of outliers. An observation
is an outlier when ``‖e‖ > k σ̂`` (k = 4.29: the 99.99% quantile of the Rayleigh
law) and more than ``min_px`` pixels; an observation the model cannot project at all
(its point lies off every calibrated ray) counts as one when its ray–point distance
is beyond the same multiple of the robust ray–point scale.

Synopsis::

    mask = detect_outliers(errors_px)                     # (M,) bool
    ms2, flagged = flag_outliers(cal, ms)                 # copy of ms with outliers rejected
    flagged["img3"]                                       # (N,) bool, True where flagged
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from core.matches import FLAG_RESIDUAL_OUTLIER, REJECTED, MatchSet

RAYLEIGH_MEDIAN = float(np.sqrt(2.0 * np.log(2.0)))     # median of ‖e‖ / σ
THRESHOLD_K = float(np.sqrt(-2.0 * np.log(1e-4)))       # 99.99 % quantile of ‖e‖ / σ (4.29)


def robust_sigma(errors: np.ndarray) -> float:
    """Per-coordinate noise σ estimated from residual lengths (M,) (NaN ignored)."""
    e = np.asarray(errors, float)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return float("nan")
    return float(np.median(e) / RAYLEIGH_MEDIAN)


def detect_outliers(errors: np.ndarray, *, k: float = THRESHOLD_K, min_error: float = 0.0,
                    sigma: float | None = None) -> np.ndarray:
    """(M,) bool: residual lengths ``errors`` (M,) beyond ``max(k σ̂, min_error)``.

    sigma: the noise scale when known; else :func:`robust_sigma`. NaN entries are not
    flagged here (see :func:`outlier_masks`).
    """
    e = np.asarray(errors, float)
    s = robust_sigma(e) if sigma is None else float(sigma)
    if not np.isfinite(s):
        return np.zeros(e.shape, bool)
    lim = max(k * s, float(min_error))
    with np.errstate(invalid="ignore"):
        return np.isfinite(e) & (e > lim)


def outlier_masks(residuals_px: dict, ray_point: dict, used: dict, *, k: float = THRESHOLD_K,
                  min_px: float = 0.0) -> tuple[dict, float]:
    """Outlier flags per image from a calibration's residuals.

    residuals_px: image id -> (N, 2) px (NaN where not projectable); ray_point: image
    id -> (N,) target units; used: image id -> (N,) bool, the observations that are
    candidates (and whose residuals define the noise scale).
    Returns ({image id: (N,) bool}, σ̂ px).
    """
    ids = list(residuals_px)
    e_px = {i: np.linalg.norm(np.asarray(residuals_px[i], float), axis=1) for i in ids}
    pool = np.concatenate([e_px[i][used[i]] for i in ids]) if ids else np.zeros(0)
    s = robust_sigma(pool)
    rp_pool = np.concatenate([np.asarray(ray_point[i], float)[used[i]] for i in ids]) \
        if ids else np.zeros(0)
    s_rp = robust_sigma(rp_pool)
    out = {}
    for i in ids:
        m = detect_outliers(e_px[i], k=k, min_error=min_px, sigma=s) & used[i]
        lost = used[i] & ~np.isfinite(e_px[i])
        if lost.any() and np.isfinite(s_rp):
            rp = np.asarray(ray_point[i], float)
            with np.errstate(invalid="ignore"):
                m |= lost & (~np.isfinite(rp) | (rp > k * s_rp))
        out[i] = m
    return out, s


def flag_outliers(calibration, matches: MatchSet, *, redetect: bool = False,
                  k: float = THRESHOLD_K, min_px: float = 0.0) -> tuple[MatchSet, dict]:
    """Write a calibration's outlier flags back into a copy of the match set.

    calibration: a :class:`core.calib.result.Calibration` whose per-image arrays are
    aligned with ``matches``' images; matches: the match set it was computed from.
    redetect: also flag, by :func:`outlier_masks` on the calibration's residuals, the
    used observations beyond ``max(k σ̂, min_px)`` (for results whose ``outliers`` were
    not set, e.g. a non-robust or parametric fit).
    Each flagged observation gets status ``REJECTED`` and the ``FLAG_RESIDUAL_OUTLIER``
    bit (the reason) in ``point_flags``. The input is not modified.
    Returns (new match set, {image id: (N,) bool flagged}).
    """
    flags = {i: np.asarray(m, bool) for i, m in calibration.outliers.items()}
    if redetect:
        used = {i: np.asarray(calibration.used.get(i, np.ones(len(r), bool)), bool)
                for i, r in calibration.residuals_px.items()}
        more, _ = outlier_masks(calibration.residuals_px, calibration.ray_point, used, k=k,
                                min_px=min_px)
        for i, m in more.items():
            flags[i] = flags.get(i, np.zeros(len(m), bool)) | m
    out = matches.copy()
    for iid, m in flags.items():
        if iid not in out.images:
            raise ValueError(f"calibration image {iid!r} is not in the match set")
        im = out.images[iid]
        if len(m) != len(im):
            raise ValueError(f"image {iid!r}: {len(m)} outlier flags for {len(im)} points")
        im.point_status = np.where(m, np.int8(REJECTED), im.point_status).astype(np.int8)
        im.point_flags = (im.point_flags | np.where(m, FLAG_RESIDUAL_OUTLIER, 0)).astype(np.uint8)
    return out, flags


def local_inconsistency(pixels: np.ndarray, points: np.ndarray, k: int = 12,
                        max_px: float = 3.0, passes: int = 3) -> np.ndarray:
    """(N,) bool: matches that disagree with their image neighbours (before calibration).

    Near a pixel the camera maps the target smoothly, so a match's target point should
    follow the quadratic map fitted (least squares) to its k nearest matches in the
    image; a wrong match sits ``max_px`` pixels or more away from that prediction (the
    distance is converted to pixels by the fitted map's local scale). Each neighbourhood
    fit is trimmed ``passes`` times of the neighbours it does not explain (so that other
    wrong matches nearby do not spoil the prediction). Used to keep the linear
    initialisation clean; the bundle adjustment then judges every observation again.
    pixels (N, 2) px; points (N, 3) target coordinates of one grid.
    """
    px = np.asarray(pixels, float)
    Q = np.asarray(points, float)
    n = len(px)
    if n < k + 1:
        return np.zeros(n, bool)
    _, nb = cKDTree(px).query(px, k=k + 1)
    nb = nb[:, 1:]
    dp = px[nb] - px[:, None, :]
    s = np.sqrt(np.mean(np.sum(dp ** 2, axis=2), axis=1))[:, None, None]
    u, v = (dp / s)[..., 0], (dp / s)[..., 1]
    A = np.stack([np.ones_like(u), u, v, u * u, u * v, v * v], axis=2)   # (N,k,6)
    dims = 2 if np.allclose(Q[:, 2], 0.0) else 3
    B = Q[nb][:, :, :dims] - Q[:, None, :dims]                          # (N,k,dims)
    w = np.ones((n, k))
    for _pass in range(passes + 1):
        AtW = A.transpose(0, 2, 1) * w[:, None, :]
        M = AtW @ A
        ok = (w.sum(axis=1) >= 8) & (np.linalg.cond(M) < 1e8)
        c = np.zeros((n, 6, dims))
        c[ok] = np.linalg.solve(M[ok], AtW[ok] @ B[ok])
        G = c[:, 1:3, :] / s                               # (N,2,dims) target per pixel
        scale = np.abs(np.linalg.det(np.einsum("nai,nbi->nab", G, G))) ** 0.25
        with np.errstate(invalid="ignore", divide="ignore"):
            r_nb = np.linalg.norm(np.einsum("nkj,njd->nkd", A, c) - B, axis=2) / scale[:, None]
        # trim the neighbours the local fit does not explain (wrong matches nearby)
        r_nb = np.where(np.isfinite(r_nb), r_nb, np.inf)
        keep = np.maximum(max_px, np.sort(r_nb, axis=1)[:, 7:8])      # at least 8 stay
        w = np.where(r_nb <= keep, 1.0, 0.0)
    err = np.linalg.norm(c[:, 0, :], axis=1)               # |prediction − own point|
    with np.errstate(invalid="ignore", divide="ignore"):
        e_px = err / scale
    return ok & np.isfinite(e_px) & (e_px > max_px)


def suspects(table, grids) -> np.ndarray:
    """(K, P) bool: observations of the pixel table (K grids × P pixels) at matches that
    disagree with their image neighbours (:func:`local_inconsistency`); grids: the K
    (image_id, pixels (N, 2), points (N, 3)) the table was built from."""
    index = {tuple(p): i for i, p in enumerate(np.round(table.pixels, 6))}
    drop = np.zeros(table.Q.shape[:2], bool)
    for k, (_, px, X) in enumerate(grids):
        bad = local_inconsistency(px, X)
        if bad.any():
            p = [index.get(tuple(q), -1) for q in np.round(px[bad], 6)]
            p = np.array([i for i in p if i >= 0], np.int64)
            drop[k, p] = True
    return drop & table.seen
