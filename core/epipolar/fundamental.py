"""Lifted fundamental matrices of every camera pair, and their construction from known cameras.

See docs/epipolar.md §2. Convention used everywhere in core.epipolar: for
image 1 (left) and image 2 (right) with lifted coordinates l1 (m1,) and l2 (m2,),

    l1^T F l2 = 0,      F (m1, m2)

and a correspondence gives the design row ``kron(l1, l2)`` for the **row-major**
flattening of F (``F.reshape(-1)``). The "persp · para" (3×4) of docs/epipolar.md (3×4) is kinds
``("persp", "para")``; ``("para", "persp")`` is its transpose (4×3).

Synopsis::

    spec = pair_spec("para", "persp")          # shape (4,3), rank 2, min 11 points
    fund = fundamental_from_cameras(cam_para, cam_persp)
    fund.F, fund.spec.lift1, fund.singular_values()
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.geometry import skew

from .cameras import KIND_LIFTING, Affine, Perspective, Unified, camera_kind, check_kind
from .errors import Degenerate, NoBilinearForm
from .lifting import D_TILDE, LIFT_DIM, lift_collineation

# dof of the catalogue (docs/epipolar.md §2.2), keyed by the unordered pair of kinds.
_DOF = {
    frozenset(["persp"]): 7, frozenset(["affine"]): 4, frozenset(["persp", "affine"]): 7,
    frozenset(["persp", "para"]): 9, frozenset(["affine", "para"]): 9, frozenset(["para"]): 9,
    frozenset(["persp", "para6"]): 11, frozenset(["persp", "division6"]): 8,
    frozenset(["persp", "division"]): 8, frozenset(["para6"]): 13,
    frozenset(["para6", "division6"]): 12, frozenset(["para", "division"]): 11,
    frozenset(["division6"]): 9, frozenset(["persp", "hyper"]): 13,
}
_SOURCE = {
    frozenset(["persp"]): "[S],[B]", frozenset(["affine"]): "[S]",
    frozenset(["persp", "affine"]): "[S]", frozenset(["persp", "para"]): "[S] eq. 8",
    frozenset(["affine", "para"]): "[S] (derived)", frozenset(["para"]): "[S]",
    frozenset(["persp", "para6"]): "[B] Table 2", frozenset(["persp", "division6"]): "[B] Table 2",
    frozenset(["persp", "division"]): "[B] (4-lift)", frozenset(["para6"]): "[B] Table 2",
    frozenset(["para6", "division6"]): "[B] eq. 29", frozenset(["para", "division"]): "[B] §6",
    frozenset(["division6"]): "[B] Table 2", frozenset(["persp", "hyper"]): "[B] eq. 31",
}


@dataclass(frozen=True)
class PairSpec:
    """What the catalogue (docs/epipolar.md §2.2) says about a pair of camera kinds.

    lift1/lift2: liftings of image 1/2; shape (m1, m2); rank; dof (None when docs/epipolar.md
    gives none); min_n: correspondences of the plain linear solve; structure: "generic"
    or "affine" (zero upper-left 2×2 block); source: the paper and equation.
    """

    kind1: str
    kind2: str
    lift1: str
    lift2: str
    shape: tuple[int, int]
    rank: int
    dof: int | None
    min_n: int
    structure: str
    source: str

    @property
    def name(self) -> str:
        return f"{self.kind1}·{self.kind2}"


def pair_spec(kind1: str, kind2: str) -> PairSpec:
    """The catalogue entry of a pair of camera kinds (docs/epipolar.md §2.2).

    Kinds: persp, affine, para (4-lift), para6 (6-lift, general H_c), division
    (4-lift), division6 (6-lift), hyper (0 < ξ < 1). Raises :class:`NoBilinearForm` for
    a hyperbolic view with anything but a perspective one.
    """
    k1, k2 = check_kind(kind1), check_kind(kind2)
    l1, l2 = KIND_LIFTING[k1][1], KIND_LIFTING[k2][1]
    pair = frozenset([k1, k2])
    rank, structure = 2, "generic"
    if "hyper" in pair:
        if pair != frozenset(["persp", "hyper"]):
            raise NoBilinearForm(
                f"{k1}·{k2}: a hyperbolic view has a lifted bilinear epipolar constraint only "
                "with a perspective view (its spurious back-projection root depends on the "
                "point, [B] §2.3 and Table 1)")
        l1 = l2 = "veronese6"  # both views lifted (eq. 31)
        rank = 3
    if pair == frozenset(["affine"]):
        structure = "affine"
    m1, m2 = LIFT_DIM[l1], LIFT_DIM[l2]
    min_n = 4 if structure == "affine" else m1 * m2 - 1
    return PairSpec(k1, k2, l1, l2, (m1, m2), rank, _DOF.get(pair), min_n, structure,
                    _SOURCE.get(pair, "derived (Plücker coplanarity)"))


@dataclass(frozen=True)
class Fundamental:
    """A lifted fundamental matrix ``l1^T F l2 = 0`` with its catalogue entry.

    F: (m1, m2), scaled to unit Frobenius norm with its largest-magnitude entry positive.
    """

    F: np.ndarray
    spec: PairSpec

    def __post_init__(self):
        F = np.asarray(self.F, float)
        if F.shape != self.spec.shape:
            raise ValueError(f"F has shape {F.shape}, the pair {self.spec.name} needs {self.spec.shape}")
        object.__setattr__(self, "F", normalize_matrix(F))

    def singular_values(self) -> np.ndarray:
        return np.linalg.svd(self.F, compute_uv=False)

    def transposed(self) -> "Fundamental":
        """The same constraint with the images swapped."""
        return Fundamental(self.F.T, pair_spec(self.spec.kind2, self.spec.kind1))

    def to_dict(self) -> dict:
        s = self.spec
        return {"kind1": s.kind1, "kind2": s.kind2, "lift1": s.lift1, "lift2": s.lift2,
                "shape": list(s.shape), "rank": s.rank, "dof": s.dof, "F": self.F.tolist(),
                "singular_values": self.singular_values().tolist()}


def normalize_matrix(F: np.ndarray) -> np.ndarray:
    """F / ‖F‖_F with the sign making the largest-magnitude entry positive."""
    F = np.asarray(F, float)
    n = np.linalg.norm(F)
    if not n > 0 or not np.isfinite(n):
        raise Degenerate("matrix is zero or not finite")
    F = F / n
    return F if F.flat[np.argmax(np.abs(F))] > 0 else -F


def same_up_to_scale(A: np.ndarray, B: np.ndarray) -> float:
    """‖Â − B̂‖_F of the normalised matrices (0 when A ~ B)."""
    return float(np.linalg.norm(normalize_matrix(A) - normalize_matrix(B)))


def relative_pose(cam_x, cam_y) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with ``y = R x + t`` between the camera frames of two central cameras."""
    R = cam_y.R @ cam_x.R.T
    return R, cam_y.R @ (cam_x.center - cam_y.center)


def essential(cam_x, cam_y) -> np.ndarray:
    """Barreto's essential matrix ``E = [t]x R`` with ``y^T E x = 0`` (3,3)."""
    R, t = relative_pose(cam_x, cam_y)
    return skew(t) @ R


def _W6() -> np.ndarray:
    W = np.zeros((6, 6))
    W[:3, 3:] = W[3:, :3] = np.eye(3)
    return W


def fundamental_from_cameras(cam1, cam2, kind1: str | None = None,
                             kind2: str | None = None) -> Fundamental:
    """Ground-truth lifted F between two known cameras (image 1 = cam1, left).

    Every pair without a hyperbolic view: two rays meet iff their Plücker
    coordinates satisfy ``d1·m2 + d2·m1 = 0``, and each camera's Plücker ray is
    linear in its lifted point, so ``F = P1^T [[0, I], [I, 0]] P2`` — for central
    pairs this is ``B1^T R1 [c2 − c1]x R2^T B2`` (Sturm eq. 8, Barreto Table 2).
    Perspective · hyperbolic: eq. 31, ``K~^{-T} D~ E~ Δ~_c^T H~_c^{-1}``.
    kind1/kind2 override the cameras' default kinds (e.g. "division6" for the 6-lift).
    """
    k1, k2 = kind1 or camera_kind(cam1), kind2 or camera_kind(cam2)
    spec = pair_spec(k1, k2)
    if "hyper" in (k1, k2):
        if k1 == "hyper":
            return fundamental_from_cameras(cam2, cam1, k2, k1).transposed()
        return Fundamental(persp_hyper_F(cam1, cam2), spec)
    F = cam1.plucker(spec.lift1).T @ _W6() @ cam2.plucker(spec.lift2)
    return Fundamental(F, spec)


def persp_hyper_F(cam_y: Perspective, cam_x: Unified) -> np.ndarray:
    """Eq. 31: the 6×6 rank-3 F with ``y~'^T F x~' = 0`` (perspective y, hyperbolic x).

    The envelope ``Γ(x+, x−)`` of both rays of x' maps through E to the line pair of
    the forward and backward epipolar lines in y.
    """
    E = essential(cam_x, cam_y)
    Ky_inv_T = np.linalg.inv(lift_collineation(cam_y.K)).T
    return Ky_inv_T @ D_TILDE @ lift_collineation(E) @ cam_x.envelope_matrix()


def sturm_persp_para_F(K_p: np.ndarray, R_p: np.ndarray, t_p: np.ndarray, R_c: np.ndarray,
                       t_c: np.ndarray, B_c: np.ndarray) -> np.ndarray:
    """Sturm's 3×4 persp · para F, corrected (docs/epipolar.md §2.2, §8):
    ``K_p^{-T} [R_p (t_c − t_p)]x R_p R_c^T B_c`` (the printed extra K_p is wrong).

    R_*, t_* are world-to-camera rotations and centres; B_c (3,4) the para back-projection
    in the para camera frame (Sturm's B_c in his frame, ``diag(1,1,-1) B_c`` in Barreto's).
    """
    return np.linalg.inv(K_p).T @ skew(R_p @ (np.asarray(t_c) - t_p)) @ R_p @ R_c.T @ B_c


def epipole_H_infinity(cam_p: Perspective, para_R: np.ndarray, para_center: np.ndarray,
                       B_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sturm eqs. 8–9: ``e_p = K_p R_p (t_c − t_p)`` (3,) and ``H_∞ = K_p R_p R_c^T B_c`` (3,4),
    with ``F ~ [e_p]x H_∞``."""
    e = cam_p.K @ cam_p.R @ (np.asarray(para_center) - cam_p.center)
    return e, cam_p.K @ cam_p.R @ para_R.T @ B_c


def affine_affine_F(a1: Affine, a2: Affine) -> np.ndarray:
    """Closed form of two affine views: ``M1^T n e3^T − e3 n^T M2``, n = r3₁ × r3₂ (3,3)."""
    n = np.cross(a1.r3, a2.r3)
    e3 = np.array([0.0, 0.0, 1.0])
    return a1.M_a().T @ np.outer(n, e3) - np.outer(e3, n) @ a2.M_a()
