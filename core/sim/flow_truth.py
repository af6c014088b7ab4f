"""Exact flow curves of a central camera under pure rotations and translations.

Ground truth for the self-calibration solvers (docs/algorithms.md §8) without images::

    from core.sim import make_camera
    from core.sim.flow_truth import meridian, rotation_flow, translation_flow
    cam = make_camera("fisheye", seed=0)
    rot = rotation_flow(cam, axis=(0, 0, 1), theta=np.radians(5),
                        starts=meridian((0, 0, 1), np.radians([5, 10, 20]), toward=(1, 0, 0)))
    tr = translation_flow(cam, direction=(1, 0, 0), through=meridian((0, 0, 1), ...))

Frames: directions are in the camera's model frame (centre at the origin); the camera
must be central. A rotation hop turns a ray by +theta about ``axis`` (right-handed), so
a hop chain p → p′ → p″ is the image of R(axis, kθ) d₀, k = 0, 1, …; the centre pixel is
the image of ``axis``. A translational flow curve is the half great circle from the
direction of motion t to −t through a given direction (the plane of t and that ray),
sampled every ``step`` rad; its centre is the focus of expansion, the image of t.
Pixels not imaged by the camera end a curve: only the contiguous imaged run through the
start direction is kept. Pixel noise σ (px, Gaussian, per coordinate) is optional.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.spatial.transform import Rotation

from core.geometry import rotation_about, unit
from core.models.base import CameraModel, ModelError
from core.selfcal.flow_affine import cycle_point
from core.selfcal.flow_curves import FlowCurve, MotionFlow


def meridian(axis, angles, toward) -> np.ndarray:
    """(M, 3) unit directions at the given angles (rad) from ``axis`` (3,), in the half
    plane of ``axis`` and ``toward`` (3,), not parallel to axis."""
    a = unit(np.asarray(axis, float))
    b = np.asarray(toward, float) - (np.asarray(toward, float) @ a) * a
    if np.linalg.norm(b) < 1e-12:
        raise ModelError("meridian: toward is parallel to the axis")
    b = unit(b)
    ang = np.atleast_1d(np.asarray(angles, float))
    return np.cos(ang)[:, None] * a + np.sin(ang)[:, None] * b


def _pixels(camera: CameraModel, dirs: np.ndarray) -> np.ndarray:
    """Pixels (n, 2) of unit directions (n, 3); NaN outside the image or where the
    camera's ray there is not the direction (a fold of the distortion)."""
    px = camera.project(np.asarray(dirs, float))
    ok = camera.in_image(px)
    if ok.any():
        _, back = camera.unproject(px[ok])
        ok[ok] = np.einsum("ij,ij->i", unit(back), dirs[ok]) > 1 - 1e-12
    px[~ok] = np.nan
    return px


def _imaged_run(px: np.ndarray, i0: int) -> slice:
    """The contiguous run of finite rows of px (n, 2) containing row i0 (empty if not)."""
    ok = np.isfinite(px).all(axis=1)
    if not ok[i0]:
        return slice(i0, i0)
    lo, hi = i0, i0 + 1
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(px) and ok[hi]:
        hi += 1
    return slice(lo, hi)


def _noisy(px: np.ndarray, sigma: float, rng) -> np.ndarray:
    return px + rng.normal(0.0, sigma, px.shape) if sigma > 0 else px


def _check_central(camera: CameraModel) -> None:
    if camera.kind != "central":
        raise ModelError(f"flow truth needs a central camera, got a {camera.kind} one")


def rotation_flow(camera: CameraModel, axis, theta: float, starts, *, name: str = "rot",
                  noise_px: float = 0.0, seed=None, min_pixels: int = 3) -> MotionFlow:
    """The hop chains of a rotation by ``theta`` rad per hop about ``axis`` (3,) through
    the centre, one per start direction (M, 3).

    A chain whose full turn is imaged is closed: its pixels are k = 0 … ⌈2π/θ⌉ − 1 and
    ``hop_count`` = 2π/θ exactly. Otherwise it is open, the imaged run of k through 0
    (in increasing k). Chains with fewer than ``min_pixels`` pixels are left out.
    centre: the image of ``axis`` (None when not imaged); ``theta`` is set.
    """
    _check_central(camera)
    if not (np.isfinite(theta) and 0 < abs(theta) < math.pi):
        raise ModelError(f"rotation angle per hop must be in (0, π) rad, got {theta!r}")
    rng = np.random.default_rng(seed)
    a = unit(np.asarray(axis, float))
    n_turn = 2 * math.pi / abs(theta)
    kmax = int(math.ceil(n_turn))
    ks = np.arange(-kmax, kmax + 1)
    rots = np.stack([rotation_about(a, k * theta) for k in ks])          # (K, 3, 3)
    curves = []
    for d0 in unit(np.asarray(starts, float).reshape(-1, 3)):
        px = _pixels(camera, rots @ d0)                                  # (K, 2)
        full = px[kmax:kmax + kmax]
        if np.isfinite(full).all() and kmax > 2:
            curves.append(FlowCurve(_noisy(full, noise_px, rng), name, hops=True, closed=True,
                                    hop_count=n_turn))
            continue
        run = px[_imaged_run(px, kmax)]
        if len(run) >= min_pixels:
            curves.append(FlowCurve(_noisy(run, noise_px, rng), name, hops=True))
    centre = _pixels(camera, a[None])[0]
    centre = _noisy(centre[None], noise_px, rng)[0] if np.isfinite(centre).all() else None
    return MotionFlow(name, "rotation", tuple(curves), centre=centre, theta=abs(theta))


def translation_flow(camera: CameraModel, direction, through, *, name: str = "trans",
                     step: float = math.radians(0.5), noise_px: float = 0.0, seed=None,
                     min_pixels: int = 3, whole: bool = False) -> MotionFlow:
    """The flow curves of a translation along ``direction`` (3,): for each direction of
    ``through`` (M, 3), the half great circle from t to −t through it, sampled every
    ``step`` rad (plus the through direction itself), ordered from the FOE outwards.
    whole: the whole great circle instead, through the FOE (−t … t … −t), as curves traced
    on both sides of an FOE in the image are joined (:mod:`core.selfcal.flow`).

    The curves are sampled, not hop chains (``hops=False``). centre: the focus of
    expansion, the image of t (None when not imaged).
    """
    _check_central(camera)
    if not (np.isfinite(step) and 0 < step < 0.5):
        raise ModelError(f"sampling step must be in (0, 0.5) rad, got {step!r}")
    rng = np.random.default_rng(seed)
    t = unit(np.asarray(direction, float))
    grid = np.arange(step - math.pi if whole else step, math.pi, step)
    curves = []
    for y in unit(np.asarray(through, float).reshape(-1, 3)):
        e = y - (y @ t) * t
        if np.linalg.norm(e) < 1e-9:
            raise ModelError("a through direction is parallel to the translation")
        e = unit(e)
        psi_y = math.atan2(y @ e, y @ t)
        psi = np.sort(np.append(grid[np.abs(grid - psi_y) > step / 4], psi_y))
        px = _pixels(camera, np.cos(psi)[:, None] * t + np.sin(psi)[:, None] * e)
        run = px[_imaged_run(px, int(np.searchsorted(psi, psi_y)))]
        if len(run) >= min_pixels:
            curves.append(FlowCurve(_noisy(run, noise_px, rng), name, hops=False))
    foe = _pixels(camera, t[None])[0]
    foe = _noisy(foe[None], noise_px, rng)[0] if np.isfinite(foe).all() else None
    return MotionFlow(name, "translation", tuple(curves), centre=foe)



def affine_flows(camera: CameraModel, directions, *, passes: int = 1, max_points: int = 12,
                 step: float = math.radians(0.5), noise_px: float = 0.0, seed=None,
                 cycles: bool = True) -> tuple[MotionFlow, ...]:
    """Translations along ``directions`` (M ≥ 4, 3) with the flow curves the constructive
    affine algorithm (docs/algorithms.md §8) uses in ``passes`` rounds: the known points
    start as the M directions and (``cycles``) the cycle points P, Q, R of step 3; each round adds the
    planes of every translation and every known point, then up to ``max_points``
    intersections of two such planes (imaged with one sign or the other) as the next
    round's known points. Each translation's flow curves are the whole lines of its
    planes (one curve a plane; a dense flow has a curve of each translation through every
    pixel, these are the ones the construction uses).
    """
    ts = unit(np.asarray(directions, float).reshape(-1, 3))
    if len(ts) < 4:
        raise ModelError("affine flows need at least 4 translation directions")
    rng = np.random.default_rng(seed)
    known = [y for t in list(ts) + (_cycles(ts[:4]) if cycles else []) for y in (t, -t)]
    for _ in range(passes):
        normals = _planes(ts, known)
        new = [y for y in _meets(normals) if not any(abs(y @ k) > 1 - 1e-9 for k in known)]
        new = [y for y in new if np.isfinite(_pixels(camera, np.array([y, -y]))).all(axis=1).any()]
        pick = rng.permutation(len(new))[:max_points]
        known += [s * new[i] for i in pick for s in (1.0, -1.0)]
    flows = []
    for m, t in enumerate(ts):
        through = [_imaged_on(camera, n, t, known) for n in _planes(t[None], known)]
        flows.append(translation_flow(camera, t, through, name=f"trans{m + 1}", step=step,
                                      noise_px=noise_px, seed=rng.integers(1 << 31), whole=True))
    return tuple(flows)


def _cycles(ts: np.ndarray) -> list:
    """The points P, Q, R (unit) of the 12 cycles of step 3 of the affine algorithm on the
    quadrangle of 4 translation directions ts (4, 3): P on t_i t_j, Q on t_i t_l, R on
    t_i t_k, with PQ through t_k, QR through t_j, RP through t_l."""
    out = []
    for i, j in itertools.permutations(range(4), 2):
        k, l = sorted(set(range(4)) - {i, j})
        lines = unit(np.cross(ts[i], ts[[j, l, k]]))
        p = cycle_point(ts[i], lines, ts[[k, j, l]])
        if p is not None:
            q = unit(np.cross(np.cross(ts[k], p), lines[1]))
            out += [p, q, unit(np.cross(np.cross(ts[j], q), lines[2]))]
    return out


def _imaged_on(camera: CameraModel, n: np.ndarray, t: np.ndarray, known: list) -> np.ndarray:
    """A direction of the plane (unit normal n) of translation t that the camera images:
    a known point of it, else one next to t (the whole line passes through the FOE)."""
    on = [y for y in known if abs(y @ n) < 1e-9 and np.linalg.norm(np.cross(y, t)) > 1e-6]
    on.append(unit(t + 0.01 * np.cross(n, t)))
    return next((y for y in on if np.isfinite(_pixels(camera, y[None])).all()), on[-1])


def _planes(ts: np.ndarray, points: list) -> np.ndarray:
    """Unit normals (n, 3) of the distinct planes through a translation direction and a
    point."""
    out: list[np.ndarray] = []
    for t in ts:
        for y in points:
            n = np.cross(t, y)
            if np.linalg.norm(n) > 1e-9 and not any(abs(unit(n) @ o) > 1 - 1e-12 for o in out):
                out.append(unit(n))
    return np.asarray(out)


def _meets(normals: np.ndarray) -> list:
    """The distinct directions (up to sign) where two of the planes meet."""
    out: list[np.ndarray] = []
    for i in range(len(normals)):
        for j in range(i + 1, len(normals)):
            y = unit(np.cross(normals[i], normals[j]))
            if not any(abs(y @ o) > 1 - 1e-9 for o in out):
                out.append(y)
    return out


def metric_flows(camera: CameraModel, alpha: float, *, theta1: float = math.radians(4),
                 theta2: float = math.radians(5), max_cone: float = math.radians(34),
                 cone_step: float = math.radians(2.5), noise_px: float = 0.0,
                 seed=None) -> tuple[tuple[MotionFlow, MotionFlow, MotionFlow], np.ndarray, np.ndarray]:
    """Two rotations (axes α apart, symmetric about z in the x–z plane, slightly tilted
    in y) and a translation orthogonal to axis 1, as the metric algorithm of
    docs/algorithms.md §8 uses them: rotation-1 chains on cones up to ``max_cone`` about
    axis 1 plus one through axis 2, rotation-2 chains on cones about axis 2 up to
    ``max_cone`` + 20° plus one through axis 1, translational curves at angles up to
    ``max_cone`` across axis 1. Returns ((rot1, rot2, trans), axis 1, axis 2)."""
    a1 = unit(np.array([math.sin(-alpha / 2), 0.02, math.cos(alpha / 2)]))
    a2 = unit(np.array([math.sin(alpha / 2), 0.0, math.cos(alpha / 2)]))
    rng = np.random.default_rng(seed)
    cones = np.arange(cone_step, max_cone + 1e-9, cone_step)
    s = rng.integers(1 << 31, size=3)
    rot1 = rotation_flow(camera, a1, theta1, np.vstack([meridian(a1, cones, a2), a2[None]]),
                         name="rot1", noise_px=noise_px, seed=s[0])
    cones2 = np.arange(cone_step, max_cone + math.radians(20), 1.2 * cone_step)
    rot2 = rotation_flow(camera, a2, theta2, np.vstack([meridian(a2, cones2, -a1), a1[None]]),
                         name="rot2", noise_px=noise_px, seed=s[1])
    t = unit(np.cross(a1, (0.0, 1.0, 0.0)))
    lines = meridian(a1, np.arange(-max_cone, max_cone + 1e-9, 1.2 * cone_step), np.cross(a1, t))
    trans = translation_flow(camera, t, lines, name="trans", noise_px=noise_px, seed=s[2])
    return (rot1, rot2, trans), a1, a2


def ray_errors(camera: CameraModel, pixels, directions, ambiguity: str = "rotation") -> np.ndarray:
    """(N,) angles (rad) between recovered directions (N, 3) and the camera's rays at their
    pixels (N, 2), after the best global rotation (``"rotation"``: scipy's
    ``Rotation.align_vectors``) or the best 3×3 transform A (``"affine"``: least squares
    on d_true × (A d) = 0, each ray up to sign). NaN where the camera does not image the
    pixel (a noisy pixel beyond a fisheye's image circle) or the direction is not finite."""
    true = unit(camera.unproject(np.asarray(pixels, float))[1])
    est = unit(np.asarray(directions, float))
    ok = np.isfinite(true).all(axis=1) & np.isfinite(est).all(axis=1)
    t, e = true[ok], est[ok]
    if ambiguity == "rotation":
        e = Rotation.align_vectors(t, e)[0].apply(e)
    elif ambiguity == "affine":
        rows = np.einsum("nij,nk->nijk", _skew(t), e).reshape(-1, 9)
        e = unit(e @ np.linalg.svd(rows)[2][-1].reshape(3, 3).T)
        e *= np.sign(np.einsum("ij,ij->i", e, t))[:, None]
    else:
        raise ModelError(f"ambiguity must be 'rotation' or 'affine', got {ambiguity!r}")
    out = np.full(len(true), np.nan)
    out[ok] = np.arctan2(np.linalg.norm(np.cross(e, t), axis=1), np.einsum("ij,ij->i", e, t))
    return out


def _skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(len(v))
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], -1), np.stack([v[:, 2], z, -v[:, 0]], -1),
                     np.stack([-v[:, 1], v[:, 0], z], -1)], 1)
