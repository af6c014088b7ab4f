"""The step's simulated demo: the exact flow curves (core.sim.flow_truth) of a simulated
pinhole with distortion under two rotations about axes through its centre and one
translation (docs/algorithms.md §8).

    cam, flows = demo_flows()      # the simulator's camera, [MotionFlow] rot1, rot2, tr1
    frame = demo_frame(cam)        # (H, W) uint8: what the camera sees at the start

The frame is a rendering of core.sim.textured's room (all three motions start there).
"""
from __future__ import annotations

import numpy as np

DEMO_SIZE = (480, 360)
#: (name, axis, Θ per hop deg) of the rotations; the translation's name and direction
ROTATIONS = (("rot1", (0.0, 0.0, 1.0), 14.0), ("rot2", (0.16, -0.1, 1.0), 14.0))
TRANSLATION = ("tr1", (1.0, 0.35, 0.25))


def demo_flows(size=DEMO_SIZE):
    """(camera, [MotionFlow]): hop chains of both rotations and the translation's curves
    through the rays of a 9 × 7 grid of pixels."""
    from core.sim import make_camera
    from core.sim.flow_truth import rotation_flow, translation_flow

    cam = make_camera("pinhole", image_size=size, fov_deg=80.0)
    w, h = size
    uu, vv = np.meshgrid(np.linspace(0.08 * w, 0.92 * w, 9), np.linspace(0.1 * h, 0.9 * h, 7))
    rays = cam.unproject(np.column_stack([uu.ravel(), vv.ravel()]))[1]
    flows = [rotation_flow(cam, axis, np.radians(deg), rays, name=name)
             for name, axis, deg in ROTATIONS]
    name, direction = TRANSLATION
    flows.append(translation_flow(cam, direction, rays, name=name, step=np.radians(2.0)))
    return cam, flows


def demo_frame(cam) -> np.ndarray:
    """(H, W) uint8: the textured room seen by ``cam`` at the identity pose."""
    from core.sim.textured import Motion, TexturedScene, render_sequence

    seq = render_sequence(cam, TexturedScene(seed=1), Motion.rotation((0.0, 0.0, 1.0), 0.0), 1,
                          supersample=1)
    return seq.images[0]
