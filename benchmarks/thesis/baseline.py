"""The rig scenes of E1 and E4 and their baseline: per-camera plane-based (Zhang)
calibration of each tile of a multi-pinhole camera, compared with the generic solution
camera by camera (relative poses of grids 2 and 3, centres)."""
from __future__ import annotations

import numpy as np

from core.calib.parametric import calibrate_parametric
from core.calib.rays import closest_point_to_lines
from core.matches import ImageMatches, MatchSet
from core.sim.truth import facing_poses

from .common import dense, lattice, rot_angle


def zhang_per_tile(cam, table, grids):
    """Per-camera pinhole calibration (core.calib.parametric, OpenCV-initialised Zhang +
    reprojection BA) of each tile of a MultiPinholeCamera from the same per-pixel matches.

    Returns per tile: (R (K,3,3), t (K,3) poses in the grid-0 frame, centre (3,) grid-0
    frame)."""
    tile = cam.tile_of(table.pixels)
    out = []
    for j, (u0, v0, w, h) in enumerate(cam.tiles):
        ms = MatchSet(image_size=(w, h))
        for k in grids:
            m = table.seen[k] & (tile == j)
            ms.add_image(ImageMatches.new(f"g{k}", table.pixels[m] - [u0, v0], np.flatnonzero(m),
                                          table.Q[k, m]))
        cal = calibrate_parametric(ms, "pinhole", image_size=(w, h))
        Rc = np.array([cal.pose(f"g{k}")[0] for k in grids])
        tc = np.array([cal.pose(f"g{k}")[1] for k in grids])
        R0, t0 = Rc[0], tc[0]
        Rg = np.array([R0.T @ Rk for Rk in Rc])
        tg = np.array([R0.T @ (tk - t0) for tk in tc])
        out.append((Rg, tg, -R0.T @ t0))
    return out


def centroid_of_grid(table, k) -> np.ndarray:
    return table.Q[k][table.seen[k]].mean(axis=0)


def rig_compare(table, R_gen, t_gen, centres_gen, zhang, scene):
    """E1 / E4 metrics of each camera: R2, R3 (rad), t2, t3, centre (% scene)."""
    rows = []
    for j, (Rz, tz, cz) in enumerate(zhang):
        r = [j + 1]
        for k in (1, 2):
            r.append(rot_angle(R_gen[k], Rz[k]))
        for k in (1, 2):
            c = centroid_of_grid(table, k)
            r.append(np.linalg.norm((R_gen[k] @ c + t_gen[k]) - (Rz[k] @ c + tz[k])) / scene * 100)
        r.append(np.linalg.norm(centres_gen[j] - cz) / scene * 100)
        rows.append(r)
    return rows


def tile_centres(cam, pixels, o, d):
    """Least-squares point of the rays of each tile (ray clustering, E1 / E4)."""
    tile = cam.tile_of(pixels)
    ok = np.isfinite(d).all(axis=1)
    return [closest_point_to_lines(o[ok & (tile == j)], d[ok & (tile == j)])
            for j in range(len(cam.tiles))]


def rig_scene(cam, seed, n_side, noise, depths=(12.0, 17.0, 23.0)):
    rng = np.random.default_rng(seed)
    R, t, _ = facing_poses(cam, 3, rng, depths=depths, tilt_deg=(20.0, 40.0))
    px = lattice(cam.image_size, n_side, int(n_side * 0.75))
    return dense(cam, R, t, px, 12.0, noise=noise, seed=seed)
