"""The step's simulated demo: the exact flow curves of a simulated pinhole with distortion
under two rotations about axes 20° apart through its centre and a translation
(``core.sim.flow_truth.metric_flows``: what the metric algorithm of docs/algorithms.md §8
uses), over a rendering of the textured room (``core.sim.textured``).

    cam, flows = demo_flows()      # the simulator's camera, [MotionFlow] rot1, rot2, trans
    frame = demo_frame(cam)        # (H, W) uint8: what the camera sees at the start
    seqs = render_sequences(folder)   # the same motions as image sequences (PNG files)
    cam, seqs = render_translations(folder)   # 4 translations of a fisheye (the affine path)
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

DEMO_SIZE = (480, 360)
ALPHA_DEG, MAX_CONE_DEG = 20.0, 30.0
#: 4 translation directions (camera frame) whose cycle triangle lies ≥ 35 px from every FOE
#: and the border of the 320×240 fisheyes of ``make_camera("fisheye", …)``
#: (benchmarks/selfcal_flow_traced.py)
FOUR_TRANSLATIONS = ((0.908, 0.265, 0.324), (0.501, -0.076, 0.862), (-0.672, 0.196, 0.714),
                     (0.55, -0.764, 0.338))


def demo_flows(size=DEMO_SIZE):
    """(camera, [MotionFlow]): rotation 1 (4° per hop), rotation 2 (5°), the translation."""
    from core.sim import make_camera

    cam = make_camera("pinhole", image_size=size, fov_deg=90.0)
    flows, _a1, _a2 = _axes(cam)
    return cam, list(flows)


def demo_frame(cam) -> np.ndarray:
    """(H, W) uint8: the textured room seen by ``cam`` at the identity pose."""
    from core.sim.textured import Motion, TexturedScene, render_sequence

    seq = render_sequence(cam, TexturedScene(seed=1), Motion.rotation((0.0, 0.0, 1.0), 0.0), 1,
                          supersample=1)
    return seq.images[0]


def render_sequences(folder, size=(320, 240), frames: int = 4, translation_frames: int = 3,
                     scene_seed: int = 1) -> list[tuple[str, str, list[str]]]:
    """The demo's three motions rendered as image sequences of the textured room seen by
    the demo's camera at ``size``: PNG files under ``folder``/rot1, rot2, trans (``frames``
    per rotation, ``translation_frames`` for the translation: its k-step flows densify the
    curves). Returns
    (name, kind, paths) per motion; the camera is ``demo_flows(size)[0]``."""
    from pathlib import Path

    import cv2

    from core.sim.textured import Motion, TexturedScene, render_sequence

    cam, flows = demo_flows(size)
    (r1, r2, _tr), a1, a2 = _axes(cam)
    t = np.cross(a1, (0.0, 1.0, 0.0))
    motions = {"rot1": Motion.rotation(a1, r1.theta), "rot2": Motion.rotation(a2, r2.theta),
               "trans": Motion.translation(t / np.linalg.norm(t), 0.1)}
    scene, out = TexturedScene(seed=scene_seed), []
    for f in flows:
        n = frames if f.kind == "rotation" else translation_frames
        seq = render_sequence(cam, scene, motions[f.name], n)
        d = Path(folder) / f.name
        d.mkdir(parents=True, exist_ok=True)
        paths = [str(d / f"{k:02d}.png") for k in range(n)]
        for p, img in zip(paths, seq.images):
            cv2.imwrite(p, img)
        out.append((f.name, f.kind, paths))
    return out


def _axes(cam):
    from core.sim.flow_truth import metric_flows
    return metric_flows(cam, math.radians(ALPHA_DEG), max_cone=math.radians(MAX_CONE_DEG), seed=0)


@lru_cache(maxsize=2)
def _translation_frames(size: tuple[int, int], frames: int, seed: int):
    from core.sim import make_camera
    from core.sim.textured import Motion, TexturedScene, render_sequence

    cam = make_camera("fisheye", size, seed)
    scene = TexturedScene(seed=seed + 1)
    return cam, [render_sequence(cam, scene, Motion.translation(np.array(t) / np.linalg.norm(t), 0.08),
                                 frames).images for t in FOUR_TRANSLATIONS]


def render_translations(folder, size=(320, 240), frames: int = 5, seed: int = 0):
    """(camera, [(name, "translation", paths)]): the textured room seen by the fisheye
    ``make_camera("fisheye", size, seed)`` under the 4 translations ``FOUR_TRANSLATIONS``
    (0.08 scene units per frame, ``frames`` each), PNG files under ``folder``/tr1 … tr4
    (rendered once per process and arguments)."""
    from pathlib import Path

    import cv2

    cam, seqs = _translation_frames(tuple(size), int(frames), int(seed))
    out = []
    for m, images in enumerate(seqs, 1):
        d = Path(folder) / f"tr{m}"
        d.mkdir(parents=True, exist_ok=True)
        paths = [str(d / f"{k:02d}.png") for k in range(len(images))]
        for p, img in zip(paths, images):
            cv2.imwrite(p, img)
        out.append((f"tr{m}", "translation", paths))
    return cam, out
