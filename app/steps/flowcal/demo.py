"""The step's simulated demo: the exact flow curves of a simulated pinhole with distortion
under two rotations about axes 20° apart through its centre and a translation
(``core.sim.flow_truth.metric_flows``: what the metric algorithm of docs/algorithms.md §8
uses), over a rendering of the textured room (``core.sim.textured``).

    cam, flows = demo_flows()      # the simulator's camera, [MotionFlow] rot1, rot2, trans
    frame = demo_frame(cam)        # (H, W) uint8: what the camera sees at the start
"""
from __future__ import annotations

import math

import numpy as np

DEMO_SIZE = (480, 360)
ALPHA_DEG, MAX_CONE_DEG = 20.0, 30.0


def demo_flows(size=DEMO_SIZE):
    """(camera, [MotionFlow]): rotation 1 (4° per hop), rotation 2 (5°), the translation."""
    from core.sim import make_camera
    from core.sim.flow_truth import metric_flows

    cam = make_camera("pinhole", image_size=size, fov_deg=90.0)
    flows, _a1, _a2 = metric_flows(cam, math.radians(ALPHA_DEG), max_cone=math.radians(MAX_CONE_DEG),
                                   seed=0)
    return cam, list(flows)


def demo_frame(cam) -> np.ndarray:
    """(H, W) uint8: the textured room seen by ``cam`` at the identity pose."""
    from core.sim.textured import Motion, TexturedScene, render_sequence

    seq = render_sequence(cam, TexturedScene(seed=1), Motion.rotation((0.0, 0.0, 1.0), 0.0), 1,
                          supersample=1)
    return seq.images[0]
