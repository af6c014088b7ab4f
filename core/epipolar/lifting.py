"""Lifted image coordinates: Sturm's 4-vector and Barreto's 6-vector Veronese map.

See docs/epipolar.md §1.6. Image points are homogeneous 3-vectors ``q``
(pixels, ``q3 = 1`` for finite points).

* Sturm's lifting (``"sturm4"``): ``q^ = (q1²+q2², q1 q3, q2 q3, q3²)``.
* Veronese lifting (``"veronese6"``): ``x~ = Γ(x, x) = (x², xy, y², xz, yz, z²)``.
* ``"plain"``: no lifting, ``q`` itself.

Synopsis::

    q = homogeneous(pixels)                 # (N,2) -> (N,3)
    l = lift(pixels, "sturm4")              # (N,4)
    Hl = lift_collineation(H)               # (6,6), gamma(H x, H y) = Hl @ gamma(x, y)
    Tl = lift_transform(T, "sturm4")        # the normalisation T (3,3) acting on q^
"""
from __future__ import annotations

import numpy as np

from core.geometry import skew  # noqa: F401  (re-exported: [v]× of the lifted-camera code)

LIFTINGS = ("plain", "sturm4", "veronese6")
LIFT_DIM = {"plain": 3, "sturm4": 4, "veronese6": 6}

#: ``D~ = diag(1,2,1,2,2,1)`` (Barreto eq. 12).
D_TILDE = np.diag([1.0, 2.0, 1.0, 2.0, 2.0, 1.0])

#: ``q^ = L x~`` (docs/epipolar.md §1.6, relation between the liftings), (4, 6).
L_6TO4 = np.array([[1, 0, 1, 0, 0, 0],
                   [0, 0, 0, 1, 0, 0],
                   [0, 0, 0, 0, 1, 0],
                   [0, 0, 0, 0, 0, 1]], dtype=float)


def check_lifting(lifting: str) -> str:
    if lifting not in LIFT_DIM:
        raise ValueError(f"unknown lifting {lifting!r}; use one of {', '.join(LIFTINGS)}")
    return lifting


def homogeneous(pixels: np.ndarray) -> np.ndarray:
    """(N,2) pixels -> (N,3) homogeneous points with third coordinate 1."""
    p = np.asarray(pixels, float).reshape(-1, 2)
    return np.column_stack([p, np.ones(len(p))])


def sturm_lift(q: np.ndarray) -> np.ndarray:
    """Sturm's lifting (eq. 4) of homogeneous points (N,3) -> (N,4)."""
    q = np.asarray(q, float).reshape(-1, 3)
    q1, q2, q3 = q.T
    return np.column_stack([q1 * q1 + q2 * q2, q1 * q3, q2 * q3, q3 * q3])


def gamma(x: np.ndarray, xb: np.ndarray) -> np.ndarray:
    """Barreto's symmetric bilinear operator Γ (eq. 6, 4th entry corrected, docs/epipolar.md §8).

    x, xb: (N,3) or (3,). Returns (N,6) (or (6,) for 1-D inputs)::

        (x x̄, (x ȳ + y x̄)/2, y ȳ, (x z̄ + z x̄)/2, (y z̄ + z ȳ)/2, z z̄)
    """
    one = np.ndim(x) == 1 and np.ndim(xb) == 1
    a = np.asarray(x, float).reshape(-1, 3)
    b = np.asarray(xb, float).reshape(-1, 3)
    out = np.column_stack([
        a[:, 0] * b[:, 0],
        (a[:, 0] * b[:, 1] + a[:, 1] * b[:, 0]) / 2,
        a[:, 1] * b[:, 1],
        (a[:, 0] * b[:, 2] + a[:, 2] * b[:, 0]) / 2,
        (a[:, 1] * b[:, 2] + a[:, 2] * b[:, 1]) / 2,
        a[:, 2] * b[:, 2],
    ])
    return out[0] if one else out


def veronese_lift(x: np.ndarray) -> np.ndarray:
    """Veronese lifting ``x~ = Γ(x, x)`` (eq. 7): (N,3) -> (N,6)."""
    return gamma(x, x)


def lift_homogeneous(q: np.ndarray, lifting: str) -> np.ndarray:
    """Lift homogeneous points (N,3) with ``lifting`` -> (N, LIFT_DIM[lifting])."""
    check_lifting(lifting)
    q = np.asarray(q, float).reshape(-1, 3)
    if lifting == "plain":
        return q.copy()
    if lifting == "sturm4":
        return sturm_lift(q)
    return veronese_lift(q)


def lift(pixels: np.ndarray, lifting: str) -> np.ndarray:
    """Lift pixels (N,2) with ``lifting`` ("plain", "sturm4", "veronese6")."""
    return lift_homogeneous(homogeneous(pixels), lifting)


# --- conics, lines, envelopes ------------------------------------------------------------
def lift_conic(C: np.ndarray) -> np.ndarray:
    """Point conic (3,3) symmetric -> ω~ = (a, 2b, c, 2d, 2e, f) (eq. 10), so x^T C x = ω~·x~."""
    C = np.asarray(C, float)
    return np.array([C[0, 0], 2 * C[0, 1], C[1, 1], 2 * C[0, 2], 2 * C[1, 2], C[2, 2]])


def conic_from_lifted(w: np.ndarray) -> np.ndarray:
    """Inverse of :func:`lift_conic`: ω~ (6,) -> symmetric (3,3) point-conic matrix."""
    a, b2, c, d2, e2, f = np.asarray(w, float).reshape(6)
    return np.array([[a, b2 / 2, d2 / 2], [b2 / 2, c, e2 / 2], [d2 / 2, e2 / 2, f]])


def lift_line(n: np.ndarray) -> np.ndarray:
    """Line n (3,) as a rank-1 conic: ``n~ = D~ Γ(n, n)`` (eq. 12), (6,)."""
    return D_TILDE @ gamma(np.asarray(n, float), np.asarray(n, float))


def lift_envelope(Cs: np.ndarray) -> np.ndarray:
    """Conic envelope (3,3) -> (a*, b*, c*, d*, e*, f*) without factors 2 (eq. 13)."""
    C = np.asarray(Cs, float)
    return np.array([C[0, 0], C[0, 1], C[1, 1], C[0, 2], C[1, 2], C[2, 2]])


def lift_collineation(H: np.ndarray) -> np.ndarray:
    """Λ(H): the 6×6 matrix with ``Γ(Hx, Hx̄) = Λ(H) Γ(x, x̄)`` (eqs. 16–17).

    With H = [v1 v2 v3] by columns,
    ``Λ(H) = [Γ(v1,v1) Γ(v1,v2) Γ(v2,v2) Γ(v1,v3) Γ(v2,v3) Γ(v3,v3)] · D~``.
    """
    H = np.asarray(H, float).reshape(3, 3)
    v1, v2, v3 = H.T
    cols = [gamma(v1, v1), gamma(v1, v2), gamma(v2, v2), gamma(v1, v3), gamma(v2, v3),
            gamma(v3, v3)]
    return np.column_stack(cols) @ D_TILDE


def sturm_lift_similarity(s: float, cx: float, cy: float) -> np.ndarray:
    """T^ (4,4) induced on q^ by the similarity ``q' = s (q − c)`` (docs/epipolar.md §1.6)."""
    s2 = s * s
    return np.array([[s2, -2 * s2 * cx, -2 * s2 * cy, s2 * (cx * cx + cy * cy)],
                     [0.0, s, 0.0, -s * cx],
                     [0.0, 0.0, s, -s * cy],
                     [0.0, 0.0, 0.0, 1.0]])


def lift_transform(T: np.ndarray, lifting: str) -> np.ndarray:
    """The matrix a 3×3 image transform T induces on lifted coordinates.

    plain: T itself; veronese6: Λ(T); sturm4: T^, only for an isotropic scaling plus
    translation ``T = [[s,0,-s cx],[0,s,-s cy],[0,0,1]]`` (a ValueError otherwise: the
    4-lift is closed only under those).
    """
    check_lifting(lifting)
    T = np.asarray(T, float).reshape(3, 3)
    if lifting == "plain":
        return T.copy()
    if lifting == "veronese6":
        return lift_collineation(T)
    T = T / T[2, 2]
    s = T[0, 0]
    if not (abs(T[1, 1] - s) <= 1e-12 * abs(s) and abs(T[0, 1]) + abs(T[1, 0]) <= 1e-12 * abs(s)
            and abs(T[2, 0]) + abs(T[2, 1]) <= 1e-12 * abs(s)):
        raise ValueError("the 4-vector lifting only carries isotropic scaling and translation")
    return sturm_lift_similarity(s, -T[0, 2] / s, -T[1, 2] / s)
