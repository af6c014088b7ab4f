"""Small camera descriptions for mixed epipolar geometry, with their lifted back-projections.

See docs/epipolar.md §1. Every camera has a world-to-camera rotation ``R``
(3,3) and its centre ``center`` (3,) in world coordinates, so that a world point X
is ``x = R (X − center)`` in the camera frame (z forward, x right, y down). This is
Sturm's parameterisation (R, t = centre); the rotation and translation of the
project-wide pose convention are ``R`` and ``−R @ center``.

Kinds (with their lifting of choice, see :data:`KIND_LIFTING`):

* :class:`Perspective` ``K R [I | −c]`` — ``"persp"``;
* :class:`Affine` (Sturm §2.2) — ``"affine"``;
* :class:`Para` para-catadioptric in Barreto's convention (ξ = 1, ``H_c`` upper
  triangular) — ``"para"`` (4-lift, similarity ``H_c`` only) or ``"para6"`` (6-lift);
* :class:`Division` division-model radial distortion — ``"division"`` (4-lift, exact) or
  ``"division6"`` (6-lift);
* :class:`Unified` sphere model with 0 < ξ < 1 — ``"hyper"`` (no linear back-projection).

Central cameras with a linear back-projection give ``back_matrix(lifting)`` (3, m):
``direction_camera ∝ back_matrix @ lift(q)``, with the sign of the true ray.

Synopsis::

    cam = Para(r=230, x0=512, y0=384, R=np.eye(3), center=np.zeros(3))
    px = cam.project(X)                       # (N,3) world -> (N,2), NaN if not imaged
    o, d = cam.rays(px)                       # world origins / unit directions (N,3)
    B = cam.back_matrix("sturm4")             # (3,4) = diag(1,1,-1) · Sturm's B_c
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from core.geometry import skew

from .errors import EpipolarError
from .lifting import check_lifting, homogeneous, lift, lift_collineation

#: Sturm's frame and Barreto's frame differ by the sign of Z (docs/epipolar.md §1.4).
FLIP_Z = np.diag([1.0, 1.0, -1.0])

#: Θ^T (3,6), para back-projection on calibrated 6-lifted points (eq. 26, corrected).
THETA_T = np.diag([2.0, 2.0, 1.0]) @ np.array([[0, 0, 0, 1, 0, 0],
                                                [0, 0, 0, 0, 1, 0],
                                                [-1, 0, -1, 0, 0, 1]], dtype=float)

#: kind -> (camera family, lifting)
KIND_LIFTING = {
    "persp": ("persp", "plain"),
    "affine": ("affine", "plain"),
    "para": ("para", "sturm4"),
    "para6": ("para", "veronese6"),
    "division": ("division", "sturm4"),
    "division6": ("division", "veronese6"),
    "hyper": ("hyper", "veronese6"),
}


def check_kind(kind: str) -> str:
    if kind not in KIND_LIFTING:
        raise ValueError(f"unknown camera kind {kind!r}; use one of {', '.join(KIND_LIFTING)}")
    return kind


def phi_T(xi_d: float) -> np.ndarray:
    """Φ^T (3,6), division back-projection on centred 6-lifted points (eq. 27, corrected)."""
    return np.diag([2.0, 2.0, 1.0]) @ np.array([[0, 0, 0, 0.5, 0, 0],
                                                 [0, 0, 0, 0, 0.5, 0],
                                                 [xi_d, 0, xi_d, 0, 0, 1]], dtype=float)


def delta_c(xi: float) -> np.ndarray:
    """Δ~_c(ξ) (6,6): lifted CPP line normal -> lifted catadioptric line image (eq. 21)."""
    a, b = 1 - xi * xi, -xi * xi
    D = np.diag([a, a, a, 1.0, 1.0, 1.0])
    D[0, 5] = D[2, 5] = b
    return D


def delta_r(xi_d: float) -> np.ndarray:
    """Δ~_r(ξ_d) (6,6): lifted line -> lifted image conic under division distortion (eq. 21)."""
    D = np.zeros((6, 6))
    D[0, 5] = D[2, 5] = xi_d
    D[3, 3] = D[4, 4] = 0.5
    D[5, 5] = 1.0
    return D


def sturm_B_c(r: float, x0: float, y0: float) -> np.ndarray:
    """Sturm's B_c (3,4) (eq. 5): ray direction in Sturm's frame = B_c q^."""
    return np.array([[0.0, 2 * r, 0.0, -2 * r * x0],
                     [0.0, 0.0, 2 * r, -2 * r * y0],
                     [1.0, -2 * x0, -2 * y0, x0 * x0 + y0 * y0 - r * r]])


def sturm_mirror_B(m: float, k: float, d: float, t1: float, t2: float) -> np.ndarray:
    """B (3,4) of Sturm's physical mirror + orthographic camera: D' = B q^ (§1.3)."""
    return np.array([
        [0.0, 4 * m * k * d, 0.0, -4 * m * k * t1],
        [0.0, 0.0, 4 * m * k * d, -4 * m * k * t2],
        [4 * m * m * d * d, -8 * m * m * d * t1, -8 * m * m * d * t2,
         4 * m * m * (t1 * t1 + t2 * t2) - k * k],
    ])


def sturm_intrinsics(m: float, k: float, d: float, t1: float, t2: float) -> tuple[float, float, float]:
    """Effective para intrinsics ``(r, x0, y0) = (k/(2md), t1/d, t2/d)`` of Sturm's setup."""
    return k / (2 * m * d), t1 / d, t2 / d


def division_B(xi_d: float, cx: float, cy: float) -> np.ndarray:
    """B_d (3,4): undistorted point ∝ B_d q^ for a division model centred at (cx, cy) (§1.6)."""
    return np.array([
        [0.0, 1.0, 0.0, -cx],
        [0.0, 0.0, 1.0, -cy],
        [xi_d, -2 * xi_d * cx, -2 * xi_d * cy, 1 + xi_d * (cx * cx + cy * cy)],
    ])


def _arr(v, shape) -> np.ndarray:
    a = np.array(v, dtype=float).reshape(shape)
    if not np.all(np.isfinite(a)):
        raise EpipolarError(f"camera parameters must be finite, got {v!r}")
    return a


@dataclass(frozen=True)
class _Camera:
    """Shared pose handling. ``image_size = (width, height)`` bounds synthetic sampling."""

    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    image_size: tuple[int, int] | None = None

    kind: ClassVar[str] = ""

    def __post_init__(self):
        R = _arr(self.R, (3, 3))
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise EpipolarError("R must be a rotation matrix")
        object.__setattr__(self, "R", R)
        object.__setattr__(self, "center", _arr(self.center, 3))

    def to_camera(self, X: np.ndarray) -> np.ndarray:
        """(N,3) world points -> (N,3) camera-frame points ``R (X − center)``."""
        return (np.asarray(X, float).reshape(-1, 3) - self.center) @ self.R.T

    def in_image(self, pixels: np.ndarray) -> np.ndarray:
        p = np.asarray(pixels, float).reshape(-1, 2)
        ok = np.isfinite(p).all(axis=1)
        if self.image_size is not None:
            w, h = self.image_size
            ok &= (p[:, 0] >= -0.5) & (p[:, 0] <= w - 0.5) & (p[:, 1] >= -0.5) & (p[:, 1] <= h - 0.5)
        return ok

    # central cameras: rays from the centre
    def back_matrix(self, lifting: str) -> np.ndarray:
        raise EpipolarError(f"a {self.kind} camera has no linear back-projection on {lifting}")

    def rays(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World rays of pixels (N,2): origins (N,3) and unit directions (N,3)."""
        d = self._directions_camera(np.asarray(pixels, float).reshape(-1, 2)) @ self.R
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return np.broadcast_to(self.center, d.shape).copy(), d

    def _directions_camera(self, pixels: np.ndarray) -> np.ndarray:
        lifting = self.default_lifting
        return lift(pixels, lifting) @ self.back_matrix(lifting).T

    def plucker(self, lifting: str) -> np.ndarray:
        """(6, m) Plücker matrix: the world ray of lifted point l is ``(d, c × d) = P @ l``."""
        D = self.R.T @ self.back_matrix(lifting)
        return np.vstack([D, skew(self.center) @ D])


@dataclass(frozen=True)
class Perspective(_Camera):
    """Pinhole ``K R [I | −c]``, K (3,3) upper triangular."""

    K: np.ndarray = field(default_factory=lambda: np.eye(3))
    kind: ClassVar[str] = "persp"
    default_lifting: ClassVar[str] = "plain"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "K", _arr(self.K, (3, 3)))

    def projection_matrix(self) -> np.ndarray:
        """(3,4) ``K R [I | −c]``."""
        return self.K @ self.R @ np.column_stack([np.eye(3), -self.center])

    def project(self, X: np.ndarray) -> np.ndarray:
        x = self.to_camera(X) @ self.K.T
        with np.errstate(invalid="ignore", divide="ignore"):
            p = x[:, :2] / x[:, 2:]
        p[x[:, 2] <= 0] = np.nan
        return p

    def back_matrix(self, lifting: str = "plain") -> np.ndarray:
        if check_lifting(lifting) != "plain":
            raise EpipolarError("a perspective view is not back-projected linearly from a "
                                f"{lifting} lifting (do not lift a perspective view)")
        return np.linalg.inv(self.K)


@dataclass(frozen=True)
class Affine(_Camera):
    """Affine camera ``P_a = [[K_a R̄, t_a], [0, d_a]]`` (Sturm §2.2).

    ``R`` is a rotation whose first two rows are R̄; ``Ka`` (2,2) upper triangular,
    ``ta`` (2,), ``da`` scalar. ``center`` is unused (the camera is at infinity).
    All rays are parallel to ``r_a3``.
    """

    Ka: np.ndarray = field(default_factory=lambda: np.eye(2))
    ta: np.ndarray = field(default_factory=lambda: np.zeros(2))
    da: float = 1.0
    kind: ClassVar[str] = "affine"
    default_lifting: ClassVar[str] = "plain"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "Ka", _arr(self.Ka, (2, 2)))
        object.__setattr__(self, "ta", _arr(self.ta, 2))

    @property
    def Rbar(self) -> np.ndarray:
        return self.R[:2]

    @property
    def r3(self) -> np.ndarray:
        return np.cross(self.R[0], self.R[1])

    def M_a(self) -> np.ndarray:
        """(3,3) rank 2 ``R̄^T K_a^{-1} [[d,0,−t1],[0,d,−t2]]`` of eq. 3 (R̄^T, not R^T)."""
        t1, t2 = self.ta
        A = np.array([[self.da, 0.0, -t1], [0.0, self.da, -t2]])
        return self.Rbar.T @ np.linalg.solve(self.Ka, A)

    def projection_matrix(self) -> np.ndarray:
        P = np.zeros((3, 4))
        P[:2, :3] = self.Ka @ self.Rbar
        P[:2, 3] = self.ta
        P[2, 3] = self.da
        return P

    def project(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, float).reshape(-1, 3)
        return (X @ (self.Ka @ self.Rbar).T + self.ta) / self.da

    def rays(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = homogeneous(pixels)
        o = q @ self.M_a().T / q[:, 2:]
        return o, np.broadcast_to(self.r3, o.shape).copy()

    def plucker(self, lifting: str = "plain") -> np.ndarray:
        if check_lifting(lifting) != "plain":
            raise EpipolarError("an affine view is not lifted")
        e3 = np.array([0.0, 0.0, 1.0])
        return np.vstack([np.outer(self.r3, e3), -skew(self.r3) @ self.M_a()])


@dataclass(frozen=True)
class Para(_Camera):
    """Para-catadioptric camera in Barreto's convention (ξ = 1), image centre along +z.

    ``H_c = [[r, skew, x0], [0, aspect·r, y0], [0, 0, 1]]``; pixels
    ``(u, v, 1) ~ H_c (x, y, z + |x|)``. With ``skew = 0, aspect = 1`` (a similarity) this is
    Sturm's model (r, x0, y0) with the Z axis flipped, and the 4-lift is exact.
    """

    r: float = 1.0
    x0: float = 0.0
    y0: float = 0.0
    skew: float = 0.0
    aspect: float = 1.0
    kind: ClassVar[str] = "para"

    def __post_init__(self):
        super().__post_init__()
        _arr([self.r, self.x0, self.y0, self.skew, self.aspect], 5)
        if self.r <= 0 or self.aspect <= 0:
            raise EpipolarError("para camera needs r > 0 and aspect > 0")

    @property
    def Hc(self) -> np.ndarray:
        return np.array([[self.r, self.skew, self.x0], [0.0, self.aspect * self.r, self.y0],
                         [0.0, 0.0, 1.0]])

    @property
    def is_similarity(self) -> bool:
        return self.skew == 0 and self.aspect == 1

    @property
    def default_lifting(self) -> str:
        return "sturm4" if self.is_similarity else "veronese6"

    def null_vector(self) -> np.ndarray:
        """n_c = (r² + x0² + y0², x0, y0, 1) (eq. 10), (4,)."""
        return np.array([self.r ** 2 + self.x0 ** 2 + self.y0 ** 2, self.x0, self.y0, 1.0])

    def project(self, X: np.ndarray) -> np.ndarray:
        x = self.to_camera(X)
        h = np.column_stack([x[:, :2], x[:, 2] + np.linalg.norm(x, axis=1)]) @ self.Hc.T
        with np.errstate(invalid="ignore", divide="ignore"):
            p = h[:, :2] / h[:, 2:]
        p[~(h[:, 2] > 1e-12 * np.linalg.norm(x, axis=1))] = np.nan
        return p

    def back_matrix(self, lifting: str | None = None) -> np.ndarray:
        lifting = check_lifting(lifting or self.default_lifting)
        if lifting == "sturm4":
            if not self.is_similarity:
                raise EpipolarError("the 4-vector lifting needs a para camera with no skew "
                                    "and unit aspect ratio; use the 6-vector lifting")
            return FLIP_Z @ sturm_B_c(self.r, self.x0, self.y0)
        if lifting == "veronese6":
            return THETA_T @ np.linalg.inv(lift_collineation(self.Hc))
        raise EpipolarError("a para-catadioptric view must be lifted (sturm4 or veronese6)")


@dataclass(frozen=True)
class Division(_Camera):
    """Division-model camera: centred pixel ``p = q − (cx, cy)`` and ray ∝
    ``K^{-1} (p_x, p_y, 1 + ξ_d |p|²)`` (eqs. 3–4; ξ_d in px⁻², barrel for ξ_d < 0).

    K (3,3) upper triangular, mapping camera rays to undistorted centred pixels.
    """

    K: np.ndarray = field(default_factory=lambda: np.eye(3))
    xi_d: float = 0.0
    cx: float = 0.0
    cy: float = 0.0
    kind: ClassVar[str] = "division"
    default_lifting: ClassVar[str] = "sturm4"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "K", _arr(self.K, (3, 3)))
        _arr([self.xi_d, self.cx, self.cy], 3)

    def centring(self) -> np.ndarray:
        """(3,3) translation taking pixels to centred pixels."""
        return np.array([[1.0, 0.0, -self.cx], [0.0, 1.0, -self.cy], [0.0, 0.0, 1.0]])

    def null_vector(self) -> np.ndarray:
        """Null vector of B_d: ``(cx² + cy² − 1/ξ_d, cx, cy, 1)`` (4,), ξ_d ≠ 0."""
        return np.array([self.cx ** 2 + self.cy ** 2 - 1 / self.xi_d, self.cx, self.cy, 1.0])

    def project(self, X: np.ndarray) -> np.ndarray:
        x = self.to_camera(X) @ self.K.T
        rho2 = x[:, 0] ** 2 + x[:, 1] ** 2
        disc = x[:, 2] ** 2 - 4 * self.xi_d * rho2
        with np.errstate(invalid="ignore", divide="ignore"):
            w = (x[:, 2] + np.sqrt(disc)) / 2
            p = x[:, :2] / w[:, None] + [self.cx, self.cy]
        p[~(w > 0)] = np.nan
        return p

    def back_matrix(self, lifting: str | None = None) -> np.ndarray:
        lifting = check_lifting(lifting or self.default_lifting)
        Kinv = np.linalg.inv(self.K)
        if lifting == "sturm4":
            return Kinv @ division_B(self.xi_d, self.cx, self.cy)
        if lifting == "veronese6":
            return Kinv @ phi_T(self.xi_d) @ lift_collineation(self.centring())
        raise EpipolarError("a division-model view must be lifted (sturm4 or veronese6)")


@dataclass(frozen=True)
class Unified(_Camera):
    """Unified sphere model ``x' = H_c ħ(x)``, ``ħ(x) = (x, y, z + ξ|x|)`` (eqs. 1–2).

    For 0 < ξ < 1 (hyperbolic) there is no linear back-projection; the lifted point
    gives the envelope of both algebraic rays, ``Γ(x+, x−) ~ envelope_matrix() @ x~'``.
    """

    xi: float = 0.5
    Hc: np.ndarray = field(default_factory=lambda: np.eye(3))
    kind: ClassVar[str] = "hyper"
    default_lifting: ClassVar[str] = "veronese6"

    def __post_init__(self):
        super().__post_init__()
        object.__setattr__(self, "Hc", _arr(self.Hc, (3, 3)))
        if not 0 < self.xi < 1:
            raise EpipolarError("Unified describes hyperbolic mirrors, 0 < xi < 1 "
                                "(use Para for xi = 1 and Perspective for xi = 0)")

    def project(self, X: np.ndarray) -> np.ndarray:
        x = self.to_camera(X)
        h = np.column_stack([x[:, :2], x[:, 2] + self.xi * np.linalg.norm(x, axis=1)]) @ self.Hc.T
        with np.errstate(invalid="ignore", divide="ignore"):
            p = h[:, :2] / h[:, 2:]
        p[~(h[:, 2] > 0)] = np.nan
        return p

    def backproject_roots(self, pixels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Both algebraic rays ``x+`` (true) and ``x−`` (spurious) (eqs. 22–23), camera frame (N,3)."""
        xp = homogeneous(pixels) @ np.linalg.inv(self.Hc).T
        n2 = (xp ** 2).sum(axis=1)
        s = np.sqrt(xp[:, 2] ** 2 + (1 - self.xi ** 2) * (xp[:, 0] ** 2 + xp[:, 1] ** 2))
        out = []
        for lam in ((xp[:, 2] * self.xi + s) / n2, (xp[:, 2] * self.xi - s) / n2):
            out.append(np.column_stack([lam * xp[:, 0], lam * xp[:, 1], lam * xp[:, 2] - self.xi]))
        return out[0], out[1]

    def _directions_camera(self, pixels: np.ndarray) -> np.ndarray:
        return self.backproject_roots(pixels)[0]

    def envelope_matrix(self) -> np.ndarray:
        """(6,6) ``Δ~_c(ξ)^T Λ(H_c)^{-1}``: lifted pixel -> Γ(x+, x−) up to scale (eq. 25)."""
        return delta_c(self.xi).T @ np.linalg.inv(lift_collineation(self.Hc))

    def back_matrix(self, lifting: str) -> np.ndarray:
        raise EpipolarError("a hyperbolic view has no linear back-projection: its spurious "
                            "root x− depends on the image point (docs/epipolar.md §1.6)")

    def plucker(self, lifting: str) -> np.ndarray:
        return self.back_matrix(lifting)


def camera_kind(cam) -> str:
    """The catalogue kind of a camera description (persp, affine, para, para6, …)."""
    if isinstance(cam, Para):
        return "para" if cam.is_similarity else "para6"
    if isinstance(cam, (Perspective, Affine, Division, Unified)):
        return cam.kind
    raise TypeError(f"not an epipolar camera description: {type(cam).__name__}")
