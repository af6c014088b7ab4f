"""Per-circle linear systems of radially symmetric self-calibration.

Reference: docs/algorithms.md §9.3 steps 1–2.

Synopsis::

    pol = polar(ref_px, other_px, centre, aspect=1.0)        # Polar: radii and angles
    circles = bin_circles(pol.r_ref, ring_width=1.0, min_matches=8)   # list of index arrays
    fit = solve_circle(pol.alpha[idx], pol.beta[idx], pol.r_other[idx], opts)   # CircleFit
    K, b, scales = stack_circles([fit.sigma for fit in fits])  # (n, 4), (2,), (n,)

A match pairs a point of the *reference* image (the thesis's image 2, on whose
distortion circles the systems are built; polar (r̆2, β)) with a point of the *other*
image (image 1; polar (r̆1, α)). Each match gives one row of Γ acting on
Σ = (k21, k22, k11, k12, b23, b13) (:func:`~.radial_geometry.azimuth_rows`); Σ is
Γ's null vector, found by RANSAC over 5-match samples and refined on the inliers.

Residual of a match: the azimuth error of α, converted to pixels at the radius r̆1 of
the other image's point (``r̆1 · |asin(row · Σ / ‖(X, Y)‖)|``, where (X, Y) is the
predicted direction of the plane point's image).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SelfCalibrationError
from .radial_geometry import azimuth_rows


@dataclass(frozen=True)
class Polar:
    """Polar coordinates about a candidate centre (arrays (N,)): radii px, angles rad."""

    r_ref: np.ndarray
    beta: np.ndarray
    r_other: np.ndarray
    alpha: np.ndarray


@dataclass(frozen=True)
class CircleOptions:
    """RANSAC over 5-match samples: ``iterations`` samples, inlier threshold
    ``threshold_px`` (azimuth error in px at the other image's radius), ``seed``."""

    iterations: int = 100
    threshold_px: float = 1.0
    seed: int = 0


@dataclass(frozen=True)
class CircleFit:
    """Σ (6,) unit, inlier mask (m,), residuals (m,) px and the singular values (6,) of Γ
    on the inliers (the last is ~0; a second small one means the circle is degenerate)."""

    sigma: np.ndarray
    inliers: np.ndarray
    residuals: np.ndarray
    singular_values: np.ndarray


def polar(ref_px: np.ndarray, other_px: np.ndarray, centre, aspect: float = 1.0) -> Polar:
    """Polar coordinates of matches about ``centre`` (u, v) px; ``aspect`` γ divides the v
    offsets so that elliptic distortion curves (non-square pixels) become circles."""
    c = np.asarray(centre, float)
    d2 = np.asarray(ref_px, float) - c
    d1 = np.asarray(other_px, float) - c
    d2[:, 1] /= aspect
    d1[:, 1] /= aspect
    return Polar(np.hypot(d2[:, 0], d2[:, 1]), np.arctan2(d2[:, 1], d2[:, 0]),
                 np.hypot(d1[:, 0], d1[:, 1]), np.arctan2(d1[:, 1], d1[:, 0]))


def bin_circles(r_ref: np.ndarray, ring_width: float = 1.0, min_matches: int = 8) -> list[np.ndarray]:
    """Indices of the matches on each distortion circle: rings ``[k w, (k+1) w)`` of the
    reference radius holding at least ``min_matches`` matches, innermost first (ring 0,
    around the centre, is skipped: its angles are undefined)."""
    k = np.floor(np.asarray(r_ref) / ring_width).astype(np.int64)
    order = np.argsort(k, kind="stable")
    ks, starts = np.unique(k[order], return_index=True)
    groups = np.split(order, starts[1:])
    return [g for kk, g in zip(ks, groups) if kk > 0 and len(g) >= min_matches]


def _null_vector(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    _, s, vt = np.linalg.svd(rows, full_matrices=len(rows) < 6)
    s_full = np.zeros(6)
    s_full[:len(s)] = s
    return vt[-1], s_full


def _null_vectors_5x6(M: np.ndarray) -> np.ndarray:
    """Null vectors (I, 6), unit, of a stack of 5×6 matrices: the signed 5×5 minors."""
    cols = np.arange(6)
    v = np.stack([(-1) ** j * np.linalg.det(M[:, :, cols != j]) for j in range(6)], axis=-1)
    n = np.linalg.norm(v, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def circle_residuals(sigma: np.ndarray, alpha, beta, r_other) -> np.ndarray:
    """Azimuth errors px of matches under Σ (see the module docstring).

    sigma: (6,) or (I, 6) candidates; alpha, beta, r_other: (m,). Returns (m,) or (I, m).
    """
    sg = np.asarray(sigma, float)[..., None, :]                       # (..., 1, 6)
    rows = azimuth_rows(alpha, beta)                                  # (m, 6)
    cb, sb = np.cos(beta), np.sin(beta)
    X = cb * sg[..., 2] + sb * sg[..., 3] + sg[..., 5]
    Y = cb * sg[..., 0] + sb * sg[..., 1] + sg[..., 4]
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.clip(np.sum(rows * sg, axis=-1) / np.hypot(X, Y), -1.0, 1.0)
    return np.asarray(r_other) * np.abs(np.arcsin(s))


def solve_circle(alpha, beta, r_other, opts: CircleOptions = CircleOptions()) -> CircleFit:
    """Σ of one distortion circle from m ≥ 5 matches (RANSAC over 5-match samples, scored
    by the truncated quadratic loss, then the null vector of Γ on the inliers).

    alpha, beta: (m,) rad, angles in the other and the reference image; r_other: (m,) px.
    Raises SelfCalibrationError with fewer than 5 matches.
    """
    alpha, beta, r_other = (np.asarray(x, float) for x in (alpha, beta, r_other))
    m = len(alpha)
    if m < 5:
        raise SelfCalibrationError(f"a distortion circle needs at least 5 matches, got {m}")
    rows = azimuth_rows(alpha, beta)
    inl = np.ones(m, bool)
    if m > 5 and opts.iterations > 0:
        rng = np.random.default_rng(opts.seed)
        samples = np.argsort(rng.uniform(size=(opts.iterations, m)), axis=1)[:, :5]
        cand = _null_vectors_5x6(rows[samples])                                # (I, 6)
        res = circle_residuals(cand, alpha, beta, r_other)                  # (I, m)
        loss = np.minimum(np.nan_to_num(res, nan=np.inf), opts.threshold_px) ** 2
        best = int(np.argmin(loss.sum(axis=1)))
        inl = res[best] <= opts.threshold_px
        if inl.sum() < 5:
            inl = np.ones(m, bool)
    sigma, s = _null_vector(rows[inl])
    res = circle_residuals(sigma, alpha, beta, r_other)
    return CircleFit(sigma, res <= opts.threshold_px, res, s)


def check_tails(sigmas: np.ndarray) -> None:
    """Raises SelfCalibrationError when (b23, b13) vanish on most circles: the motion keeps
    the optical axis' image fixed (e.g. a pure translation along the axis); sigmas (n, 6)
    unit Σ."""
    if np.median(np.linalg.norm(np.asarray(sigmas, float)[:, 4:6], axis=1)) < 1e-6:
        raise SelfCalibrationError(
            "b13 = b23 = 0 on every circle: the motion maps the distortion centre onto "
            "itself (e.g. a pure translation along the optical axis towards a "
            "fronto-parallel plane); the circles' scales cannot be made common")


def stack_circles(sigmas: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The common scale of §9.3 step 2 by least squares on both b23 and b13.

    sigmas: n vectors Σ (6,) of unknown scale. The common (b23, b13) is the principal
    direction of the per-circle (b23, b13) (unit); circle i's scale s_i minimises
    ``‖s_i (b23_i, b13_i) - b‖``. Returns K (n, 4) = rows s_i (k21, k22, k11, k12),
    b (2,) = (b23, b13) and the scales (n,).
    Raises SelfCalibrationError when b13 = b23 = 0 (the scale is undefined: a motion that
    keeps the optical axis' image fixed, e.g. a pure translation along the axis).
    """
    S = np.array(sigmas, float)
    tails = S[:, 4:6]
    check_tails(S)
    _, _, vt = np.linalg.svd(tails)
    b = vt[0]
    if np.sum(tails @ b) < 0:
        b = -b
    scales = (tails @ b) / np.einsum("ij,ij->i", tails, tails)
    return S[:, :4] * scales[:, None], b, scales
