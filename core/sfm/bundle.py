"""Ray–point bundle adjustment for structure from motion (spec §7.4).

Observation m says that point ``C[point[m]]`` (world frame) lies on the ray
``(A[m], B[m])`` of view ``view[m]`` (that view's model frame). With the view's pose
``X_world = R_v X_v + t_v`` the point in the view's frame is ``y = R_vᵀ (C − t_v)``; its
offset from the ray across the ray is ``q = Eᵀ (y − A)`` (2,), ``E`` two unit vectors
orthogonal to ``B``: ``‖q‖ = ‖(I − R B Bᵀ Rᵀ)(C − R A − t)‖``, the spec's distance.
The residual (``cost``) is

* ``"angle"`` (default): ``k q / ‖y − A‖``, the sine of the angle between the ray and
  the point seen from the ray's origin, times the ray's pixel scale ``k`` (px/rad, from
  its camera model: the residual is then ≈ an image offset in px, the pixels' noise
  model). It does not change when the scene and the central cameras' positions are
  scaled together, so the scale is free wherever a non-central camera observes it;
* ``"distance"``: the spec's ``q``, in scene units. It weighs a point by its depth (an
  angular pixel error is a distance growing with depth), and falls with the square of
  the scene's scale: with the scale free it shrinks the scene towards the cameras where
  the rig observes the scale weakly (E8's stereo + fisheye: 88 % distance error), so it
  is only meaningful with ``fix_scale`` (``benchmarks/sfm.py`` compares both).

The calibration is fixed, or (``refine_rays``) every ray seen from two views or more
is refined as a line (4 unknowns, :func:`refined_ray_residual`).

Unknowns: per view v ≥ 1 a rotation vector ``w`` (``R_v = exp([w]×) R_v⁰``) and a shift
``δ`` (``t_v = t_v⁰ + δ``), both 0 at the start;
per point ``C`` (3). Gauge: view 0 is fixed (the world frame). Scale: with
``fix_scale=True`` (two central cameras: the scale is not observable) ``‖t_1‖`` is held
at its start value, ``t_1 = ‖t_1⁰‖ · unit(u⁰ + P δ)`` with 2 unknowns δ on the tangent
plane of the unit start direction ``u⁰`` (P (3, 2) its basis).

The Jacobian is analytic and sparse (per observation: the 6 pose columns of its view and
the 3 of its point); scipy ``least_squares`` (TRF) solves with it: dense SVD steps up to
``DENSE_LIMIT`` unknowns, beyond by LSMR on the sparse matrix with tight tolerances
(``LSMR_TOL``) and the unknowns scaled by the Jacobian's column norms (``x_scale="jac"``:
a Jacobi preconditioning of LSMR; without it LSMR stalled on refined rays), whose steps
are then as accurate as the dense ones: the same optimum in about as many iterations
(noise-free refined rays converge linearly: 42 instead of 4), while the dense step's
cost grows with the cube of the unknowns (``benchmarks/sfm.py --sections ba``, one run
each: 107 points dense 6× the sparse time, 304 points 78×, same iterations and cost;
earlier, without the scaling, 943 points 280 s, 820×). The cost history
is recorded without callbacks: TRF evaluates the Jacobian once at the start and once after every
accepted step, so the Jacobian function records ½Σ‖r‖² at each of its calls;
``history[k]`` is the cost after k accepted steps and ``iterations = len(history) − 1``.

Synopsis::

    res = ray_point_ba(view, point, A, B, R, t, C, pixel_scale=k, loss="huber", f_scale=2.0)
    res.R, res.t, res.points, res.history, res.iterations, res.rms
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import scipy.sparse as sp
from scipy.optimize import least_squares

from core.geometry import d_rot_x, d_rot_y, frame_of, rodrigues, rot_x, rot_y, skew
from core.jobs import Cancelled, is_cancelled

from .errors import SfmError

LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")
TR_SOLVERS = ("auto", "lsmr", "exact")
DENSE_LIMIT = 100           # "auto": unknowns up to which the steps are dense (tiny problems,
                            # where the SVD costs less than LSMR's iterations) ...
LSMR_TOL = 1e-12            # ... beyond, LSMR with atol = btol = this

# residual(y (M, 3), extra unknowns (k,)) -> (r (M, 2), dr/dy (M, 2, 3), None or (dr/d extra
# (M, 2, q), their indices (M, q) into the extra unknowns, -1 for none)): the per-observation
# cost in the view frame
ResidualFn = Callable[[np.ndarray, np.ndarray], tuple]


@dataclass(frozen=True)
class BundleResult:
    """A bundle adjustment's outcome.

    R (V, 3, 3), t (V, 3): view poses (view frame → world); points (P, 3) world;
    history (iterations + 1,): ½Σ‖r‖² at the start and after each accepted step;
    iterations: accepted steps; rms, rms_start: √(Σ‖r_m‖²/M) at the end and start
    (the residuals' units: px with pixel scales); residuals (M, 2);
    nfev: residual evaluations; method: "ray-point" or "reprojection"; success, message:
    from least_squares; ray_origins, ray_directions (K, 3): the rays per ray id after their
    refinement (``refine_rays``), else None.
    """

    R: np.ndarray
    t: np.ndarray
    points: np.ndarray
    history: np.ndarray
    iterations: int
    rms: float
    rms_start: float
    residuals: np.ndarray
    nfev: int
    method: str
    success: bool
    message: str
    ray_origins: np.ndarray | None = None
    ray_directions: np.ndarray | None = None

    def summary(self) -> dict:
        """JSON-safe figures: method, iterations, rms, rms_start, history, nfev."""
        return {"method": self.method, "iterations": int(self.iterations),
                "rms": float(self.rms), "rms_start": float(self.rms_start),
                "history": [float(c) for c in self.history], "nfev": int(self.nfev)}


def d_rodrigues(w: np.ndarray) -> np.ndarray:
    """(3, 3, 3) derivatives ∂exp([w]×)/∂w_i (first axis i) of a rotation vector w (3,)
    (Gallego & Yezzi 2015: (w_i [w]× + [w × (I − R) e_i]×) R / ‖w‖²; [e_i]× at w = 0)."""
    th2 = float(w @ w)
    E = np.eye(3)
    if th2 < 1e-16:
        return skew(E)
    R = rodrigues(w)
    out = [(w[i] * skew(w) + skew(np.cross(w, (E - R)[:, i]))) @ R / th2 for i in range(3)]
    return np.stack(out)


class PoseLayout:
    """Parameter vector (poses of views 1.., then points) and its Jacobian structure.

    R0 (V, 3, 3), t0 (V, 3): start poses; n_points: P; fix_scale: hold ‖t_1‖ (see the
    module docstring); n_extra: unknowns after the points (refined rays). Layout: per view
    v ≥ 1, 3 rotation then 3 (or, for view 1 with fix_scale, 2) translation unknowns; then
    3 per point; then the extra ones.
    """

    def __init__(self, R0: np.ndarray, t0: np.ndarray, n_points: int, fix_scale: bool,
                 n_extra: int = 0):
        self.R0, self.t0 = np.asarray(R0, float), np.asarray(t0, float)
        self.n_extra = int(n_extra)
        self.V, self.P = len(self.R0), int(n_points)
        self.fix_scale = bool(fix_scale) and self.V > 1
        if self.fix_scale:
            s = float(np.linalg.norm(self.t0[1]))
            if not s > 0:
                raise SfmError("the scale cannot be fixed: view 1 starts at the origin")
            self.s, self.u0 = s, self.t0[1] / s
            self.Pt = frame_of(self.u0[None])[0][:, :2]
        widths = [0] + [6] * (self.V - 1)
        if self.fix_scale:
            widths[1] = 5
        self.width = np.array(widths)
        self.offset = np.concatenate([[0], np.cumsum(widths)])[:-1]
        self.n_pose = int(np.sum(widths))
        self.n = self.n_pose + 3 * self.P + self.n_extra

    def x0(self, points: np.ndarray) -> np.ndarray:
        return np.concatenate([np.zeros(self.n_pose), np.asarray(points, float).ravel(),
                               np.zeros(self.n_extra)])

    def extra(self, x: np.ndarray) -> np.ndarray:
        """The extra unknowns (n_extra,) (refined rays), after the points."""
        return x[self.n_pose + 3 * self.P:]

    def unpack(self, x: np.ndarray):
        """R (V, 3, 3), t (V, 3), C (P, 3), dR (V, 3, 3, 3) = ∂R_v/∂w_i, dt1 (3, 2) or None."""
        R, t = self.R0.copy(), self.t0.copy()
        dR = np.zeros((self.V, 3, 3, 3))
        dt1 = None
        for v in range(1, self.V):
            o = self.offset[v]
            w = x[o:o + 3]
            R[v] = rodrigues(w) @ self.R0[v]
            dR[v] = d_rodrigues(w) @ self.R0[v]
            if v == 1 and self.fix_scale:
                q = self.u0 + self.Pt @ x[o + 3:o + 5]
                n = np.linalg.norm(q)
                u = q / n
                t[v] = self.s * u
                dt1 = self.s * (np.eye(3) - np.outer(u, u)) / n @ self.Pt
            else:
                t[v] = self.t0[v] + x[o + 3:o + 6]
        return R, t, x[self.n_pose:self.n_pose + 3 * self.P].reshape(self.P, 3), dR, dt1

    def view_points(self, x: np.ndarray, view: np.ndarray, point: np.ndarray):
        """Points in their view frames y (M, 3) and ∂y/∂(pose (M, 3, 6), point (M, 3, 3))."""
        R, t, C, dR, dt1 = self.unpack(x)
        Rt = np.transpose(R[view], (0, 2, 1))
        diff = C[point] - t[view]
        y = np.einsum("mij,mj->mi", Rt, diff)
        d_pose = np.zeros((len(view), 3, 6))
        d_pose[:, :, :3] = np.einsum("mkji,mj->mik", dR[view], diff)
        d_pose[:, :, 3:] = -Rt
        if dt1 is not None:
            one = view == 1
            d_pose[one, :, 3:5] = -Rt[one] @ dt1
            d_pose[one, :, 5] = 0.0
        return y, d_pose, Rt

    def jacobian(self, view: np.ndarray, point: np.ndarray, G: np.ndarray,
                 d_pose: np.ndarray, d_point: np.ndarray, extra=None) -> sp.csr_matrix:
        """Sparse (2M, n) Jacobian from dr/dy G (M, 2, 3), the chain blocks and the extra
        unknowns' block (see ResidualFn)."""
        M = len(view)
        Jp = G @ d_pose                                          # (M, 2, 6)
        Jc = G @ d_point                                         # (M, 2, 3)
        rows2 = np.arange(2 * M).reshape(M, 2, 1)
        pc = self.n_pose + 3 * point[:, None] + np.arange(3)     # (M, 3)
        rows = [np.broadcast_to(rows2, (M, 2, 3)).ravel()]
        cols = [np.broadcast_to(pc[:, None, :], (M, 2, 3)).ravel()]
        vals = [Jc.ravel()]
        posed = view > 0
        if posed.any():
            wd = self.width[view[posed]]
            k = np.arange(6)
            keep = k[None, :] < wd[:, None]                      # (Mp, 6)
            pcol = self.offset[view[posed]][:, None] + k[None, :]
            rr = np.broadcast_to(rows2[posed], (posed.sum(), 2, 6))
            cc = np.broadcast_to(pcol[:, None, :], rr.shape)
            mask = np.broadcast_to(keep[:, None, :], rr.shape)
            rows.append(rr[mask])
            cols.append(cc[mask])
            vals.append(Jp[posed][mask])
        if extra is not None:
            Je, ce = extra
            rr = np.broadcast_to(rows2, (M, 2, ce.shape[1]))
            cc = np.broadcast_to(ce[:, None, :], rr.shape)
            mask = cc >= 0
            rows.append(rr[mask])
            cols.append(self.n_pose + 3 * self.P + cc[mask])
            vals.append(Je[mask])
        return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(2 * M, self.n))


def check_observations(view, point, R, t, points) -> tuple[np.ndarray, np.ndarray]:
    """Validated int index arrays (M,), (M,); SfmError on a bad shape or index."""
    view, point = np.asarray(view), np.asarray(point)
    V, P = len(R), len(points)
    if np.shape(R) != (V, 3, 3) or np.shape(t) != (V, 3) or np.shape(points) != (P, 3):
        raise SfmError("poses must be (V, 3, 3), (V, 3) and points (P, 3)")
    if view.ndim != 1 or view.shape != point.shape or len(view) == 0:
        raise SfmError("view and point must be non-empty index arrays of one length (M,)")
    if not (np.issubdtype(view.dtype, np.integer) and np.issubdtype(point.dtype, np.integer)):
        raise SfmError("view and point indices must be integers")
    if view.min() < 0 or view.max() >= V or point.min() < 0 or point.max() >= P:
        raise SfmError("an observation's view or point index is out of range")
    if V < 2:
        raise SfmError("bundle adjustment needs at least 2 views")
    if not (np.isfinite(R).all() and np.isfinite(t).all() and np.isfinite(points).all()):
        raise SfmError("start poses and points must be finite")
    return view.astype(np.int64), point.astype(np.int64)


def solve(layout: PoseLayout, view, point, points, residual: ResidualFn, method: str, *,
          loss: str = "linear", f_scale: float = 1.0, max_iter: int = 200,
          tol: float = 1e-12, tr_solver: str = "auto", cancel=None) -> BundleResult:
    """Minimise Σ ρ(‖residual(y_m)‖²) over poses and points (see the module docstring);
    tr_solver: "lsmr" (sparse), "exact" (the dense Jacobian, SVD steps) or "auto" (exact
    up to ``DENSE_LIMIT`` unknowns)."""
    if loss not in LOSSES:
        raise SfmError(f"unknown loss {loss!r}; known: {', '.join(LOSSES)}")
    if tr_solver not in TR_SOLVERS:
        raise SfmError(f"unknown trust-region solver {tr_solver!r}; known: {', '.join(TR_SOLVERS)}")
    if tr_solver == "auto":
        tr_solver = "exact" if layout.n <= DENSE_LIMIT else "lsmr"
    cache: dict = {}
    history: list[float] = []

    def evaluate(x):
        if cache.get("x") is not None and np.array_equal(cache["x"], x):
            return cache["r"], cache["parts"]
        if is_cancelled(cancel):
            raise Cancelled("cancelled")
        y, d_pose, d_point = layout.view_points(x, view, point)
        r, G, extra = residual(y, layout.extra(x))
        cache.update(x=x.copy(), r=r, parts=(G, d_pose, d_point, extra))
        return r, cache["parts"]

    def fun(x):
        return evaluate(x)[0].ravel()

    def jac(x):
        r, parts = evaluate(x)
        history.append(0.5 * float(np.sum(r ** 2)))
        J = layout.jacobian(view, point, *parts)
        return J.toarray() if tr_solver == "exact" else J

    x0 = layout.x0(points)
    r0 = evaluate(x0)[0]
    if not np.isfinite(r0).all():
        raise SfmError(f"{method} bundle adjustment: the start has non-finite residuals")
    sol = least_squares(fun, x0, jac=jac, method="trf", loss=loss, f_scale=f_scale,
                        ftol=tol, xtol=tol, gtol=tol, max_nfev=max_iter,
                        x_scale="jac" if tr_solver == "lsmr" else 1.0, tr_solver=tr_solver,
                        tr_options={"atol": LSMR_TOL, "btol": LSMR_TOL} if tr_solver == "lsmr" else {})
    r = evaluate(sol.x)[0]
    R, t, C, _, _ = layout.unpack(sol.x)
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))  # noqa: E731
    res = BundleResult(R=R, t=t, points=C.copy(), history=np.array(history),
                       iterations=len(history) - 1, rms=rms(r), rms_start=rms(r0),
                       residuals=r, nfev=int(sol.nfev), method=method,
                       success=bool(sol.success), message=str(sol.message))
    rays = getattr(residual, "rays", None)
    return res if rays is None else replace(res, **dict(zip(
        ("ray_origins", "ray_directions"), rays(layout.extra(sol.x)))))


COSTS = ("angle", "distance")


def _as_angles(q, G, w, k, Je=None, dn_extra=None):
    """The metric offsets q (M, 2) of points from rays, with ∂q/∂y G (M, 2, 3), turned into
    angles ``k q / ‖w‖`` (w (M, 3) the point from the ray's origin, k (M,) the rays' pixel
    scales) and their derivatives; Je (M, 2, q), dn_extra (M, q): ∂q and ∂‖w‖ with respect
    to extra unknowns, or None."""
    n = np.linalg.norm(w, axis=1)[:, None]
    kn = (k[:, None] / n)[:, :, None]
    qn = (q / n)[:, :, None]                                 # ∂(1/‖w‖) = −∂‖w‖ / ‖w‖²
    Ga = kn * (G - qn * (w / n)[:, None, :])
    if Je is None:
        return kn[:, :, 0] * q, Ga, None
    return kn[:, :, 0] * q, Ga, kn * (Je - qn * dn_extra[:, None, :])


def pixel_scales(weights, M: int) -> np.ndarray:
    """(M,) validated pixel scales (px/rad) of M rays, ones for None; SfmError if bad."""
    k = np.ones(M) if weights is None else np.asarray(weights, float)
    if k.shape != (M,) or not (np.isfinite(k).all() and (k > 0).all()):
        raise SfmError("pixel_scale must give a positive finite scale per observation (M,)")
    return k


def ray_point_residual(origins: np.ndarray, directions: np.ndarray, cost: str = "angle",
                       pixel_scale=None) -> ResidualFn:
    """The ray–point residual of rays A, B (M, 3) in the view frames: "distance", the
    spec's metric offset Eᵀ(y − A) (M, 2); "angle", that offset over the distance ‖y − A‖
    from the ray's origin, times the rays' pixel scale (M,) px/rad (default 1: radians)."""
    E = frame_of(directions)[:, :, :2]
    Et = np.transpose(E, (0, 2, 1))
    A = np.asarray(origins, float)
    k = pixel_scales(pixel_scale, len(A))

    def residual(y, _extra=None):
        q = np.einsum("mij,mj->mi", Et, y - A)
        return (q, Et, None) if cost == "distance" else _as_angles(q, Et, y - A, k)

    return residual


def refined_ray_residual(origins, directions, ray, view, cost: str = "angle",
                         pixel_scale=None) -> tuple[ResidualFn, int]:
    """The ray–point residual with the rays seen from ≥ 2 views refined, and its number of
    extra unknowns.

    ray (M,) int: the ray of each observation (one id = one pixel of one camera; its
    observations must carry the same origin and direction). A refined ray keeps 4
    unknowns, as a line has 4 degrees of freedom (spec §5.5): with U = (e1, e2, B) its
    start frame, ``U ← U Rx(a) Ry(b)`` and its origin shifted across it,
    ``A ← A + s1 e1 + s2 e2``. The residual's ``rays(extra)`` gives the rays (origins
    (K, 3), unit directions (K, 3)) per distinct ray id in increasing order. cost,
    pixel_scale: as :func:`ray_point_residual`.
    """
    A, B, ray = np.asarray(origins, float), np.asarray(directions, float), np.asarray(ray)
    k = pixel_scales(pixel_scale, len(A))
    if ray.shape != (len(A),) or not np.issubdtype(ray.dtype, np.integer):
        raise SfmError("ray must give an integer ray id per observation (M,)")
    ids, inv = np.unique(ray, return_inverse=True)
    first = np.unique(inv, return_index=True)[1]
    A0, U = A[first], frame_of(B[first])
    if not (np.allclose(A, A0[inv], atol=1e-12) and np.allclose(B, B[first][inv], atol=1e-12)):
        raise SfmError("observations of one ray id must share its origin and direction")
    pairs = np.unique(np.column_stack([inv, view]), axis=0)
    refined = np.bincount(pairs[:, 0], minlength=len(ids)) >= 2
    slot = np.full(len(ids), -1)
    slot[refined] = np.arange(refined.sum())
    sl = slot[inv]
    cols = np.where(sl[:, None] >= 0, 4 * sl[:, None] + np.arange(4), -1)

    def lines(xe):
        p = np.zeros((len(ids), 4))
        p[refined] = xe.reshape(-1, 4)
        F = U @ rot_x(p[:, 0]) @ rot_y(p[:, 1])
        return p, F, A0 + np.einsum("kij,kj->ki", U[:, :, :2], p[:, 2:])

    def residual(y, xe):
        p, F, Ao = lines(xe)
        Et = np.transpose(F[inv][:, :, :2], (0, 2, 1))
        w = y - Ao[inv]
        Je = np.zeros((len(y), 2, 4))
        dF = (U @ d_rot_x(p[:, 0]) @ rot_y(p[:, 1]), U @ rot_x(p[:, 0]) @ d_rot_y(p[:, 1]))
        for j, D in enumerate(dF):
            Je[:, :, j] = np.einsum("mji,mj->mi", D[inv][:, :, :2], w)
        Je[:, :, 2:] = -Et @ U[inv][:, :, :2]
        q = np.einsum("mij,mj->mi", Et, w)
        if cost == "distance":
            return q, Et, (Je, cols)
        dn = np.zeros((len(y), 4))
        dn[:, 2:] = -np.einsum("mi,mij->mj", w / np.linalg.norm(w, axis=1)[:, None],
                               U[inv][:, :, :2])
        r, G, Je = _as_angles(q, Et, w, k, Je, dn)
        return r, G, (Je, cols)

    def rays(xe):
        _, F, Ao = lines(xe)
        return Ao, F[:, :, 2]

    residual.rays = rays
    return residual, 4 * int(refined.sum())


def ray_point_ba(view, point, origins, directions, R, t, points, *, cost: str = "angle",
                 pixel_scale=None, fix_scale: bool = False, ray=None, refine_rays: bool = False,
                 loss: str = "linear", f_scale: float = 1.0, max_iter: int = 200,
                 tr_solver: str = "auto", cancel=None) -> BundleResult:
    """Ray–point bundle adjustment (spec §7.4), the calibration fixed or refined.

    view, point: (M,) int observation indices; origins, directions: (M, 3) the observed
    rays in their view's model frame (unit directions); R (V, 3, 3), t (V, 3): start poses
    (view frame → world, view 0 is kept); points (P, 3): start points, world frame;
    cost: "angle" (default: the point's offset from the ray as seen from the ray's origin,
    times pixel_scale (M,) px/rad, default 1) or "distance" (the spec's metric offset: it
    falls with the square of the scene's scale, so only with ``fix_scale``; module
    docstring); fix_scale: hold ‖t_1‖ (two central cameras); ray (M,) int and
    refine_rays: refine each ray seen from ≥ 2 views (:func:`refined_ray_residual`; the
    result's ray_origins / ray_directions); loss, f_scale: scipy's robust loss and its
    scale (residual units: px with pixel scales); max_iter: residual evaluations at most;
    tr_solver: "auto", "lsmr" or "exact" (:func:`solve`).
    """
    view, point = check_observations(view, point, R, t, points)
    A, B = np.asarray(origins, float), np.asarray(directions, float)
    if A.shape != (len(view), 3) or B.shape != A.shape or not (np.isfinite(A).all()
                                                                and np.isfinite(B).all()):
        raise SfmError("origins and directions must be finite (M, 3) arrays")
    if cost not in COSTS:
        raise SfmError(f"unknown ray-point cost {cost!r}; known: {', '.join(COSTS)}")
    residual, n_extra = ray_point_residual(A, B, cost, pixel_scale), 0
    if refine_rays:
        if ray is None:
            raise SfmError("refine_rays needs the ray id of every observation")
        residual, n_extra = refined_ray_residual(A, B, ray, view, cost, pixel_scale)
    layout = PoseLayout(R, t, len(points), fix_scale, n_extra)
    return solve(layout, view, point, points, residual, "ray-point", loss=loss,
                 f_scale=f_scale, max_iter=max_iter, tr_solver=tr_solver, cancel=cancel)
