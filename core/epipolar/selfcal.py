"""Self-calibration of a para-catadioptric camera from plane homographies and F's.

References: docs/epipolar.md §4.2, §4.3, §4.5.

Everything reads the calibration vector ``n_c = (r² + x0² + y0², x0, y0, 1)``
(Sturm eq. 10), the null vector of the para back-projection B_c:

* plane homography (3×4): its null vector is n_c;
* k ≥ 2 fundamental matrices with different baselines: n_c spans the intersection of
  their para-side null spaces;
* one F plus the image centre (mirror-rim fit): one linear condition fixes n_c;
* one 4×4 F between two views of the same para camera: left ∩ right null spaces.

One F alone leaves a one-parameter family (a conformal "boost" along the baseline
moves no epipolar circle) and is refused with :class:`Underdetermined`.

Synopsis::

    intr = para_from_homography(H)                        # ParaIntrinsics(r, x0, y0)
    intr = calibrate_para(fundamentals=[(F1, "right"), (F2, "left")])
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import NoValidCamera, Underdetermined

ONE_F_REASON = (
    "one fundamental matrix leaves the para-catadioptric intrinsics undetermined: n_c is only "
    "confined to F's 2-D null space, a one-parameter family of (r, x0, y0) that all explain F "
    "exactly (even with a calibrated partner); add a second F with another baseline, a plane "
    "homography, the image centre (mirror-rim fit), or use two views of the same para camera")


@dataclass(frozen=True)
class ParaIntrinsics:
    """Para intrinsics (pixels): radius of the horizon image r and image centre (x0, y0)."""

    r: float
    x0: float
    y0: float

    def null_vector(self) -> np.ndarray:
        return np.array([self.r ** 2 + self.x0 ** 2 + self.y0 ** 2, self.x0, self.y0, 1.0])

    def to_dict(self) -> dict:
        return {"r": self.r, "x0": self.x0, "y0": self.y0}


def intrinsics_from_null_vector(v: np.ndarray) -> ParaIntrinsics:
    """(r, x0, y0) from ``v ~ n_c`` (4,): ``x0 = v2/v4, y0 = v3/v4, r = sqrt(v1/v4 − x0² − y0²)``.

    Raises :class:`NoValidCamera` when v4 = 0 or the radicand is not positive.
    """
    v = np.asarray(v, float).reshape(4)
    if not abs(v[3]) > 1e-12 * np.linalg.norm(v):
        raise NoValidCamera("calibration vector has v4 = 0: no finite image centre")
    x0, y0 = v[1] / v[3], v[2] / v[3]
    r2 = v[0] / v[3] - x0 * x0 - y0 * y0
    if not r2 > 0:
        raise NoValidCamera(f"r² = {r2:.4g} ≤ 0: the calibration vector lies on or inside the "
                            "lifted quadric, no para camera fits (noise or wrong model)")
    return ParaIntrinsics(float(np.sqrt(r2)), float(x0), float(y0))


def para_from_homography(H: np.ndarray) -> ParaIntrinsics:
    """Para intrinsics from a 3×4 plane homography para -> perspective/affine (Sturm §4.1)."""
    H = np.asarray(H, float)
    if H.shape != (3, 4):
        raise ValueError(f"need a 3×4 homography from a 4-lifted para view, got {H.shape}")
    return intrinsics_from_null_vector(np.linalg.svd(H)[2][-1])


def _para_side(F: np.ndarray, side: str) -> np.ndarray:
    """F oriented with the para view on the right, unit Frobenius norm."""
    if side not in ("left", "right"):
        raise ValueError("side must be 'left' or 'right' (where the para view is in F)")
    F = np.asarray(F, float)
    F = F.T if side == "left" else F
    if F.shape[1] != 4:
        raise ValueError(f"the para side of F must be 4-lifted, got shape {F.shape}")
    return F / np.linalg.norm(F)


def _null_basis(F: np.ndarray, dim: int = 2) -> np.ndarray:
    return np.linalg.svd(F)[2][-dim:].T


def para_from_fundamentals(fundamentals) -> ParaIntrinsics:
    """Para intrinsics from k ≥ 2 fundamental matrices of the same para camera (Sturm §4.2).

    fundamentals: sequence of ``(F, side)``, side = "right" when the para view is F's
    right factor (``l_other^T F q^ = 0``), "left" otherwise. Each F is scaled to unit norm,
    the stack's last right singular vector is n_c. One F is refused (Underdetermined).
    """
    Fs = [_para_side(F, side) for F, side in fundamentals]
    if len(Fs) < 2:
        raise Underdetermined(ONE_F_REASON)
    M = np.vstack(Fs)
    _, s, Vt = np.linalg.svd(M)
    if s[-2] < 1e-8 * s[0]:
        raise Underdetermined("the fundamental matrices share a 2-D null space (parallel "
                              "baselines): " + ONE_F_REASON.split(": ", 1)[1])
    return intrinsics_from_null_vector(Vt[-1])


def para_from_fundamental_and_centre(F: np.ndarray, side: str, x0: float, y0: float) -> ParaIntrinsics:
    """Para intrinsics from one F and a known image centre (x0, y0) (epipolar.md §4.3, derived).

    Solves ``(N w)_2 = x0 (N w)_4``, ``(N w)_3 = y0 (N w)_4`` in the least-squares sense.
    """
    N = _null_basis(_para_side(F, side))
    A = np.vstack([N[1] - x0 * N[3], N[2] - y0 * N[3]])
    w = np.linalg.svd(A)[2][-1]
    v = N @ w
    intr = intrinsics_from_null_vector(v)
    return ParaIntrinsics(intr.r, float(x0), float(y0))


def para_from_same_camera(F: np.ndarray) -> ParaIntrinsics:
    """Intrinsics shared by both views of a 4×4 para · para F (docs/epipolar.md §4.3, derived):
    n_c is the intersection of its left and right null spaces (null vector of [N_r, −N_l])."""
    F = np.asarray(F, float)
    if F.shape != (4, 4):
        raise ValueError(f"need a 4×4 para · para F, got {F.shape}")
    Nr, Nl = _null_basis(F), _null_basis(F.T)
    w = np.linalg.svd(np.hstack([Nr, -Nl]))[2][-1]
    return intrinsics_from_null_vector(Nr @ w[:2])


def calibrate_para(*, homography: np.ndarray | None = None, fundamentals=(),
                   centre=None, same_camera_F: np.ndarray | None = None) -> ParaIntrinsics:
    """Para intrinsics by whichever route the inputs allow (epipolar.md §4.5); refuses one F alone.

    homography: 3×4 plane homography para -> perspective; fundamentals: sequence of
    ``(F, side)``; centre: known image centre (x0, y0) used with one F; same_camera_F:
    4×4 F between two views of this para camera.
    """
    if homography is not None:
        return para_from_homography(homography)
    if same_camera_F is not None:
        return para_from_same_camera(same_camera_F)
    fundamentals = list(fundamentals)
    if len(fundamentals) >= 2:
        return para_from_fundamentals(fundamentals)
    if len(fundamentals) == 1 and centre is not None:
        (F, side), = fundamentals
        return para_from_fundamental_and_centre(F, side, *centre)
    if len(fundamentals) == 1:
        raise Underdetermined(ONE_F_REASON)
    raise Underdetermined("no data: give a plane homography, fundamental matrices, or a "
                          "para · para F of the same camera")
