"""The step's simulated demo: exact hop chains of a simulated camera under two rotations
about axes through its centre and one translation (docs/algorithms.md §8).

    cam, flows = demo_flows()      # the simulator's camera, [MotionFlow] rot1, rot2, tr1

A hop chain starts at a pixel, takes its ray d and follows the scene point seen there
from frame to frame: ``R^k d`` under a rotation R per frame, ``X − k s t`` under a
translation s t of the camera per frame (X at a depth on the ray). A rotation chain
that stays in the image for a whole turn is closed, with hop count 2π / Θ.
"""
from __future__ import annotations

import numpy as np

from core.geometry import rotation_about
from core.selfcal.flow_curves import FlowCurve, MotionFlow

DEMO_SIZE = (480, 360)
#: (name, axis, Θ per hop deg) of the rotations, the translation's direction and step
ROTATIONS = (("rot1", (0.0, 0.0, 1.0), 14.0), ("rot2", (0.16, -0.1, 1.0), 14.0))
TRANSLATION = ("tr1", (1.0, 0.35, 0.25), 0.25)


def _prefix(px: np.ndarray, size) -> np.ndarray:
    """The rows of ``px`` before the first one outside the image (or NaN)."""
    w, h = size
    inside = np.isfinite(px).all(1) & (px[:, 0] >= -0.5) & (px[:, 0] <= w - 0.5) \
        & (px[:, 1] >= -0.5) & (px[:, 1] <= h - 0.5)
    stop = np.flatnonzero(~inside)
    return px[:stop[0]] if len(stop) else px


def rotation_flow(cam, name: str, axis, theta: float, starts: np.ndarray) -> MotionFlow:
    """Hop chains of ``cam`` rotating by ``theta`` rad per frame about ``axis`` (3,)."""
    R = rotation_about(axis, theta)
    n_turn = 2 * np.pi / theta
    steps = int(np.floor(n_turn))
    curves = []
    for d in cam.unproject(starts)[1]:
        rays = [d]
        for _ in range(steps):
            rays.append(R @ rays[-1])
        px = cam.project(10.0 * np.array(rays))
        chain = _prefix(px, cam.image_size)
        closed = len(chain) == len(px)
        if len(chain) >= 3:
            curves.append(FlowCurve(chain, name, closed=closed, hop_count=n_turn if closed else None))
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    centre = _prefix(cam.project(10.0 * a[None]), cam.image_size)
    return MotionFlow(name, "rotation", tuple(curves), centre=centre[0] if len(centre) else None,
                      theta=theta)


def translation_flow(cam, name: str, direction, step: float, starts: np.ndarray,
                     depths: np.ndarray, hops: int = 14) -> MotionFlow:
    """Hop chains of ``cam`` translating by ``step`` along ``direction`` (3,) per frame,
    scene points at ``depths`` along the start pixels' rays."""
    t = np.asarray(direction, float) / np.linalg.norm(direction)
    curves = []
    for d, z in zip(cam.unproject(starts)[1], depths):
        X = z * d - step * np.arange(hops + 1)[:, None] * t
        chain = _prefix(cam.project(X), cam.image_size)
        if len(chain) >= 3:
            curves.append(FlowCurve(chain, name))
    foe = _prefix(cam.project(10.0 * t[None]), cam.image_size)
    return MotionFlow(name, "translation", tuple(curves), centre=foe[0] if len(foe) else None)


def demo_flows(size=DEMO_SIZE, seed: int = 0):
    """(camera, [MotionFlow]): a simulated pinhole with distortion, two rotations and a
    translation, exact hop chains from a grid of start pixels."""
    from core.sim import make_camera

    cam = make_camera("pinhole", image_size=size, fov_deg=80.0)
    w, h = size
    uu, vv = np.meshgrid(np.linspace(0.08 * w, 0.92 * w, 9), np.linspace(0.1 * h, 0.9 * h, 7))
    starts = np.column_stack([uu.ravel(), vv.ravel()])
    flows = [rotation_flow(cam, name, axis, np.radians(deg), starts) for name, axis, deg in ROTATIONS]
    depths = np.random.default_rng(seed).uniform(4.0, 9.0, len(starts))
    name, direction, step = TRANSLATION
    flows.append(translation_flow(cam, name, direction, step, starts, depths))
    return cam, flows
