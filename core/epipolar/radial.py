"""Radial distortion from a para · division pair: Barreto's two-step estimator (epipolar.md §5).

A para view (left, 4-lift, skewless with unit aspect) and a division-model view
(right, 4-lift, known distortion centre): ``q^_para^T F q^_div = 0``, F (4,4) rank 2,
``F = B_para^T E K^{-1} B_d(ξ_d)``. The right null space of F contains B_d's null
vector ``(−1/ξ_n, 0, 0, 1)`` (distortion-centred coordinates scaled by s, ξ_n = ξ_d/s²):
the combination with zero entries 2–3 gives ξ_d; the other one maps to the undistorted
epipole. Step 2 re-fits a 4×3 G on (para, undistorted) and returns ``F = G B_d(ξ_d)``.
The para intrinsics are not recovered (one F; :mod:`core.epipolar.selfcal`).

Synopsis::

    res = para_division_two_step(px_para, px_div, centre=(640, 426.5), ransac=True)
    res.xi_d, res.corner_displacement((1280, 853)), res.fundamental
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cameras import division_B
from .errors import NoValidCamera
from .estimate import _check_pixels, estimate_fundamental, normalising_transform
from .fundamental import Fundamental, pair_spec
from .lifting import lift, lift_transform
from .ransac import ransac_fundamental


@dataclass(frozen=True)
class ParaDivisionResult:
    """xi_d (px⁻²); epipole: undistorted epipole of the division view (2,) px (NaN at
    infinity); first: the 4×4 linear F; fundamental: the structured re-fit ``G B_d(ξ_d)``;
    inliers (N,) bool (all True without RANSAC); centre (2,) the distortion centre."""

    xi_d: float
    epipole: np.ndarray
    first: Fundamental
    fundamental: Fundamental
    inliers: np.ndarray
    centre: np.ndarray

    def corner_displacement(self, image_size) -> float:
        """``|r_u − r_d|`` (px) at the image corner farthest from the centre, ``r_u = r_d/(1 + ξ r_d²)``."""
        w, h = image_size
        corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [-0.5, h - 0.5], [w - 0.5, h - 0.5]])
        r_d = np.linalg.norm(corners - self.centre, axis=1).max()
        return float(abs(r_d / (1 + self.xi_d * r_d * r_d) - r_d))

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Undistorted pixels (N,2) of distorted pixels of the division view."""
        p = np.asarray(pixels, float).reshape(-1, 2) - self.centre
        return p / (1 + self.xi_d * (p ** 2).sum(axis=1))[:, None] + self.centre


def xi_from_fundamental(F: np.ndarray, centre, scale: float) -> tuple[float, np.ndarray]:
    """ξ_d (px⁻²) and the undistorted epipole (2,) px from a 4×4 para · division F.

    docs/epipolar.md §5 step 3.

    centre (2,): distortion centre; scale: isotropic scale s of the normalised frame.
    """
    c = np.asarray(centre, float).reshape(2)
    T = np.array([[scale, 0, -scale * c[0]], [0, scale, -scale * c[1]], [0, 0, 1.0]])
    Fn = np.asarray(F, float) @ np.linalg.inv(lift_transform(T, "sturm4"))
    N = np.linalg.svd(Fn)[2][-2:].T  # (4,2) right null space, normalised frame
    _, _, Wt = np.linalg.svd(N[1:3])
    w, w_perp = Wt[-1], Wt[0]
    v = N @ w
    if abs(v[0]) < 1e-12 * np.linalg.norm(v):
        raise NoValidCamera("F's null space gives no distortion (ξ = ∞): not a para · division pair")
    xi_n = -v[3] / v[0]
    e = division_B(xi_n, 0.0, 0.0) @ (N @ w_perp)
    with np.errstate(invalid="ignore", divide="ignore"):
        epi = e[:2] / e[2] / scale + c
    return float(xi_n * scale * scale), epi


def para_division_two_step(px_para: np.ndarray, px_div: np.ndarray, centre, *,
                           ransac: bool = False, threshold: float = 1.0, seed: int | None = 0,
                           max_iterations: int = 20000, progress=None,
                           cancel=None) -> ParaDivisionResult:
    """Barreto's two-step para + radial distortion estimation (docs/epipolar.md §5).

    px_para, px_div: (N,2) pixels of the para and division views; centre: the known
    distortion centre (2,) px. With ``ransac`` the 4×4 step runs in LO-RANSAC (minimal
    sample 15; with half the matches wrong, as in [B], that takes ~50 000 samples, so
    raise ``max_iterations``) and the re-fit uses its inliers only.
    """
    p1, p2 = _check_pixels(px_para, px_div)
    c = np.asarray(centre, float).reshape(2)
    spec = pair_spec("para", "division")
    if ransac:
        res = ransac_fundamental(p1, p2, spec, threshold=threshold, seed=seed,
                                 max_iterations=max_iterations, progress=progress, cancel=cancel)
        first, inl = res.fundamental, res.inliers
    else:
        first, inl = estimate_fundamental(p1, p2, spec, centre2=c), np.ones(len(p1), bool)
    s = normalising_transform(p2[inl], c)[0, 0]
    xi_d, epi = xi_from_fundamental(first.F, c, s)
    Bd = division_B(xi_d, c[0], c[1])
    u = lift(p2, "sturm4") @ Bd.T  # centred undistorted points, homogeneous
    und = u[:, :2] / u[:, 2:]
    G = estimate_fundamental(p1[inl], und[inl], "para", "persp")
    return ParaDivisionResult(xi_d, epi, first, Fundamental(G.F @ Bd, spec), inl, c)
