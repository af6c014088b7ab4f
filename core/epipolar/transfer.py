"""Calibration transfer between a para-catadioptric and a perspective camera.

References: docs/epipolar.md §4.4–§4.6.

* :func:`focal_from_para`: the focal length of the perspective camera from a 3×4 F
  and a calibrated para camera (Sturm §4.3, Kruppa equations in SVD form).
* The reverse direction (para from perspective) is :func:`core.epipolar.selfcal.calibrate_para`:
  one F does not determine it, whatever is known about the perspective camera.
* :func:`essential_from_fundamental`: ``E = K_p^T F B^+`` once both are calibrated.

Synopsis::

    f = focal_from_para(F, ParaIntrinsics(230, 512, 384), K_known)   # F: persp (3) · para (4)
"""
from __future__ import annotations

import numpy as np

from .cameras import FLIP_Z, sturm_B_c
from .errors import NoValidCamera
from .selfcal import ParaIntrinsics


def para_back_matrix(intr: ParaIntrinsics) -> np.ndarray:
    """(3,4) para back-projection on the 4-lift, Barreto frame: ``diag(1,1,-1) B_c``."""
    return FLIP_Z @ sturm_B_c(intr.r, intr.x0, intr.y0)


def _persp_left(F: np.ndarray, para_side: str) -> np.ndarray:
    F = np.asarray(F, float)
    F = F.T if para_side == "left" else F
    if F.shape != (3, 4):
        raise ValueError(f"need a persp (3) · para (4) fundamental matrix, got {F.shape}")
    return F


def focal_from_para(F: np.ndarray, para: ParaIntrinsics, K_known: np.ndarray | None = None,
                    para_side: str = "right") -> float:
    """Focal length f of the perspective camera, ``K_p = K_known · diag(f, f, 1)`` (Sturm §4.3).

    ``G ~ K_known^T F B^+ ~ diag(1,1,f) [t]x R``; with ``G = U diag(r, s, 0) V^T``,
    ``f² = (s² u32² − r² u31²) / (r² (u11² + u21²) − s² (u12² + u22²))``.
    K_known: (3,3) known part (principal point, aspect, skew), identity if None.
    Raises :class:`NoValidCamera` for a non-positive radicand (happens under noise).
    """
    F = _persp_left(F, para_side)
    Kk = np.eye(3) if K_known is None else np.asarray(K_known, float)
    G = Kk.T @ F @ np.linalg.pinv(para_back_matrix(para))
    U, sv, _ = np.linalg.svd(G)
    r, s = sv[0], sv[1]
    num = s * s * U[2, 1] ** 2 - r * r * U[2, 0] ** 2
    den = r * r * (U[0, 0] ** 2 + U[1, 0] ** 2) - s * s * (U[0, 1] ** 2 + U[1, 1] ** 2)
    f2 = num / den if den != 0 else np.nan
    if not f2 > 0:
        raise NoValidCamera(f"focal radicand {f2:.4g} ≤ 0: F and the para calibration are "
                            "inconsistent (noise or a wrong para calibration)")
    return float(np.sqrt(f2))


def focal_sensitivity(F: np.ndarray, para: ParaIntrinsics, K_known: np.ndarray | None = None,
                      para_side: str = "right") -> np.ndarray:
    """Relative change of :func:`focal_from_para` per pixel of r, x0, y0 (3,), by central
    differences of ±1 px; inf where a shifted para calibration gives no focal length.

    The transfer solves one Kruppa equation exactly, so it has no residual to show a bad
    input; this is its conditioning: with a para calibration good to δ px, f is good to
    about ``δ · ‖sensitivity‖`` (relative).
    """
    f = focal_from_para(F, para, K_known, para_side)
    p = np.array([para.r, para.x0, para.y0], float)
    out = np.full(3, np.inf)
    for i, d in enumerate(np.eye(3)):
        try:
            hi = focal_from_para(F, ParaIntrinsics(*(p + d)), K_known, para_side)
            lo = focal_from_para(F, ParaIntrinsics(*(p - d)), K_known, para_side)
        except NoValidCamera:
            continue
        out[i] = (hi - lo) / (2.0 * f)
    return out


def essential_from_fundamental(F: np.ndarray, K_p: np.ndarray, para: ParaIntrinsics,
                               para_side: str = "right") -> np.ndarray:
    """Essential matrix between rays ``E = K_p^T F B^+`` (3,3), unit norm (docs/epipolar.md §4.6):
    ``d_persp^T E d_para = 0`` for camera-frame rays (Barreto frame on the para side)."""
    F = _persp_left(F, para_side)
    E = np.asarray(K_p, float).T @ F @ np.linalg.pinv(para_back_matrix(para))
    return E / np.linalg.norm(E)
