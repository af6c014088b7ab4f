"""The many-grid scenes of E5–E7 (complete calibration by pose chaining): grids spread
over a camera's whole field, each overlapping its neighbours, observed per pixel; the
scenes and the noise-free fisheye calibration are built once per run (:func:`fill_cache`)."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from core.calib.chain import calibrate_generic
from core.matches import MatchSet
from core.sim import make_camera, planar_grid
from core.sim.scenes import errors as chain_errors
from core.sim.truth import facing_poses

from .common import PITCH, SIGMA, angle_rad, dense_matchset, lattice, poses_along, scene_size


@dataclass
class ChainScene:
    """A many-grid scene: simulator type and camera, its per-pixel matches, the truth
    (camera-frame poses R, t), the % scene denominator, the lattice pixels and the grids'
    half-size (target units)."""

    typ: str
    cam: object
    ms: MatchSet
    truth: dict
    scene: float
    pixels: np.ndarray
    half: float


def cover_poses(cam, K, half, rng, overlap=3.0, tilt=(0.0, 30.0)):
    """K grid poses spread over the whole field of ``cam``, overlapping their neighbours.

    Centre pixels by farthest-point sampling of the pixels that have rays; each grid sits on
    its pixel's ray, at the distance where its angular size is ``overlap`` × the angle to
    the nearest other centre ray (so that neighbouring grids share pixels for chaining)."""
    px = lattice(cam.image_size, 48, 36)
    o, d = cam.unproject(px)
    ok = np.isfinite(d).all(axis=1)
    px, o, d = px[ok], o[ok], d[ok]
    sel = [int(np.argmin(np.linalg.norm(px - px.mean(axis=0), axis=1)))]
    dist = np.linalg.norm(px - px[sel[0]], axis=1)
    while len(sel) < K:
        j = int(np.argmax(dist))
        sel.append(j)
        dist = np.minimum(dist, np.linalg.norm(px - px[j], axis=1))
    Rs, ts = [], []
    for j in sel:
        others = [i for i in sel if i != j]
        ang = angle_rad(np.repeat(d[j:j + 1], len(others), 0), d[others]).min()
        D = float(np.clip(half / np.tan(min(overlap * ang, 2.6) / 2), 2.0, 30.0))
        R, t = poses_along(d[j], o[j], [D], tilt, rng, jitter=0.1 * half)
        Rs.append(R[0])
        ts.append(t[0])
    return np.array(Rs), np.array(ts)


def chain_scene(typ, K, seed, step, sigma, half=5.0) -> ChainScene:
    """K grids (2·half units square, pitch 1) over the camera's field (3 grids: one
    direction, 12–23 units away, like E1), per-pixel matches on a ``step``-px lattice."""
    cam = make_camera(typ, seed=seed)
    rng = np.random.default_rng(seed)
    if K == 3:
        half = 12.0
        R, t, _ = facing_poses(cam, 3, rng, depths=(12.0, 17.0, 23.0), tilt_deg=(20.0, 40.0))
    else:
        R, t = cover_poses(cam, K, half, rng)
    _, pts = planar_grid(int(2 * half) + 1, int(2 * half) + 1, PITCH)
    pts = pts - np.array([half, half, 0.0])
    w, h = cam.image_size
    uu, vv = np.meshgrid(np.arange(step / 2, w, step), np.arange(step / 2, h, step))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    ms = dense_matchset(cam, R, t, px, half, noise=sigma, seed=seed)
    X = np.vstack([pts @ R[k].T + t[k] for k in range(K)])
    return ChainScene(typ, cam, ms, {"R": R, "t": t, "camera": cam}, scene_size(X), px, half)


def run_chain(sc: ChainScene, kind: str, robust: bool = False):
    t0 = time.perf_counter()
    try:
        cal = calibrate_generic(sc.ms, kind, image_size=tuple(sc.cam.image_size), robust=robust)
    except ValueError as e:
        return None, f"failed: {str(e)[:90]}", time.perf_counter() - t0
    return cal, "", time.perf_counter() - t0


CHAIN_K = {False: 20, True: 10}         # grids of the many-grid scenes (full / quick)


CHAIN_STEP = {False: 14, True: 20}      # pixel lattice step (px)


def chain_scenes(quick, sigma):
    """The scenes of E5–E7 (cached per run)."""
    K, step = CHAIN_K[quick], CHAIN_STEP[quick]
    return {
        "pinhole": chain_scene("pinhole", 3, 0, step, sigma),
        "fisheye": chain_scene("fisheye", K, 0, step, sigma),
        "spherical": chain_scene("spherical", K, 0, step, sigma),
        "hyperbolic-offaxis": chain_scene("hyperbolic-offaxis", K, 0, step, sigma),
        "rig": chain_scene("rig", 3, 0, step, sigma),
    }


def fill_cache(cache: dict, quick: bool, exact: bool) -> None:
    """Put the scenes of E5–E7 (σ = SIGMA) in ``cache["scenes"]``; with ``exact``, also the
    noise-free fisheye scene's central calibration (``cache["exact_fisheye"]``, for E7's
    exactness check) and E6's noise-free exactness rows (``cache["exact_rows"]``)."""
    cache["scenes"] = chain_scenes(quick, SIGMA)
    if not exact:
        return
    fz = chain_scene("fisheye", CHAIN_K[quick], 0, CHAIN_STEP[quick], 0.0)
    cz, _, _ = run_chain(fz, "central")
    cache["exact_fisheye"] = {("fisheye", "C"): cz}
    if cz is not None:
        err = chain_errors(cz, fz.ms, fz.truth)
        cache["exact_rows"] = [("E6 fisheye C, noise-free: ray angle RMS (rad)",
                                float(np.radians(np.sqrt(np.mean(err["angle"] ** 2))))),
                               ("E6 fisheye C, noise-free: ray–point RMS (% scene)",
                                cz.ray_point_rms() / fz.scene * 100)]
