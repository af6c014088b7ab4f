"""The simulated pair of the Structure-from-motion step: a textured room corner (a back
wall, a side wall and the floor, pairwise perpendicular) seen by two calibrated cameras.

    views = demo_views(("pinhole", "fisheye"))   # [(image (H, W) uint8, model, R, t), ...]
    img = render_planes(model, R, t, PLANES)     # any camera model at any pose

Frames: the world is view 0's model frame; a pose (R, t) maps the view's model frame into
the world, X_world = R X_view + t (as ``core.sim.sfm_scenes``). Scene units: the room
corner is 12 wide, 8 high, 8 deep, 6–14 in front of view 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from core.geometry import rotation_about
from core.sim import make_camera


@dataclass(frozen=True)
class Plane:
    """A textured rectangle: corner (3,), edge vectors eu, ev (3,) (its sides), texture seed."""

    corner: tuple
    eu: tuple
    ev: tuple
    seed: int


#: back wall z = 14, side wall x = -6, floor y = 4 (y points down)
PLANES = (Plane((-6.0, -4.0, 14.0), (12.0, 0.0, 0.0), (0.0, 8.0, 0.0), 1),
          Plane((-6.0, -4.0, 6.0), (0.0, 0.0, 8.0), (0.0, 8.0, 0.0), 2),
          Plane((-6.0, 4.0, 6.0), (12.0, 0.0, 0.0), (0.0, 0.0, 8.0), 3))
TEXTURE_PX = 1024
#: the views' poses (view → world)
POSES = ((np.eye(3), np.zeros(3)),
         (rotation_about(np.array([0.0, 1.0, 0.0]), np.radians(-12.0)), np.array([2.5, -0.5, 3.0])))


def texture(seed: int, size: int = TEXTURE_PX) -> np.ndarray:
    """(size, size) float32 grey texture in [0, 255]: blobs at several scales, distinct
    everywhere (for SIFT)."""
    rng = np.random.default_rng(seed)
    out = np.zeros((size, size), np.float32)
    for cells, weight in ((6, 1.0), (24, 0.8), (96, 0.7), (256, 0.5), (512, 0.35)):
        coarse = rng.uniform(size=(cells, cells)).astype(np.float32)
        out += weight * cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC)
    out -= out.min()
    return 20 + 215 * out / max(float(out.max()), 1e-6)


def render_planes(model, R, t, planes=PLANES, size_px: int = TEXTURE_PX) -> np.ndarray:
    """Image (H, W) uint8 of ``planes`` seen by ``model`` at pose (R, t) (view → world):
    each pixel's ray hits the nearest rectangle in front; 0 where it hits none or has no ray."""
    w, h = model.image_size
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    o, d = model.unproject(np.column_stack([u.ravel(), v.ravel()]))
    o, d = o @ np.asarray(R).T + np.asarray(t), d @ np.asarray(R).T
    depth = np.full(len(o), np.inf)
    img = np.zeros(len(o), np.float32)
    for pl in planes:
        c, eu, ev = (np.asarray(x, float) for x in (pl.corner, pl.eu, pl.ev))
        n = np.cross(eu, ev)
        with np.errstate(invalid="ignore", divide="ignore"):
            lam = ((c - o) @ n) / (d @ n)
            X = o + lam[:, None] * d - c
            a, b = X @ eu / (eu @ eu), X @ ev / (ev @ ev)
        hit = (lam > 0) & (lam < depth) & (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
        if not hit.any():
            continue
        mx = np.where(hit, a * (size_px - 1), -1).astype(np.float32).reshape(h, w)
        my = np.where(hit, b * (size_px - 1), -1).astype(np.float32).reshape(h, w)
        tex = cv2.remap(texture(pl.seed, size_px), mx, my, cv2.INTER_LINEAR).ravel()
        img[hit], depth[hit] = tex[hit], lam[hit]
    return np.clip(np.round(img), 0, 255).astype(np.uint8).reshape(h, w)


def demo_views(cameras=("pinhole", "fisheye"), sizes=((640, 480), (1280, 960))):
    """[(image (H, W) uint8, model, R (3, 3), t (3,))] of the room corner: view 0 at the
    origin looking along +z, view 1 moved 2.5 right, 0.5 up and 3 forward, turned 12°
    towards the corner; ``sizes``: (width, height) px of each view's camera (the fisheye's
    200° need more pixels for the same detail)."""
    out = []
    for k, (name, size, (R, t)) in enumerate(zip(cameras, sizes, POSES)):
        model = make_camera(name, image_size=size, seed=k + 1)
        out.append((render_planes(model, R, t), model, R, t))
    return out
