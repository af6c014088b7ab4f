"""Flow curves on simulated textured scenes (docs/algorithms.md §8, issue #15 parts 1–3):
prints markdown tables.

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/selfcal_flow.py [--noise 0 2 4]

1. Rendering speed: one 640×480 frame (2 × 2 supersampling) of the textured room per
   camera type, against DIS two-way flow of the same pair at full resolution, timed in
   the same run (the ratio is what to compare across machines).
2. Accuracy, 320×240, rotation of 2π/57.3 per frame about an axis ~6° off the optical
   axis, 4 frames, per camera type and image noise (grey levels): DIS matches against
   the simulator's true matches; single hops of the flow curves against the true flow;
   Θ from the hop counts; the centre pixel against the axis's true image.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from core.geometry import rotation_about
from core.selfcal.flow import motion_flow
from core.selfcal.matching import dis_matches, two_way_flow
from core.sim import make_camera
from core.sim.textured import Motion, TexturedScene, render_sequence, true_matches

TYPES = ("pinhole", "fisheye", "parabolic", "hyperbolic")
AXIS = np.array([0.06, -0.08, 1.0])
ANGLE = 2 * np.pi / 57.3


def speed_table(scene: TexturedScene) -> None:
    print("| camera | render 640×480 frame, s | DIS two-way flow, s | ratio |")
    print("|---|---|---|---|")
    for kind in TYPES:
        cam = make_camera(kind, (640, 480), seed=1)
        render_sequence(cam, scene, Motion.rotation(AXIS, ANGLE), 1)           # warm the scene cache
        t0 = time.perf_counter()
        seq = render_sequence(cam, scene, Motion.rotation(AXIS, ANGLE), 2)
        t_render = (time.perf_counter() - t0) / 2
        t0 = time.perf_counter()
        two_way_flow(*seq.images)
        t_dis = time.perf_counter() - t0
        print(f"| {kind} | {t_render:.2f} | {t_dis:.2f} | {t_render / t_dis:.1f} |")


def accuracy_row(kind: str, scene: TexturedScene, noise: float) -> str:
    cam = make_camera(kind, (320, 240), seed=2)
    seq = render_sequence(cam, scene, Motion.rotation(AXIS, ANGLE), 4, noise_sigma=noise, seed=3)
    m = dis_matches(seq.images[0], seq.images[1], step=4.0)
    e = np.linalg.norm(m.dst - true_matches(cam, scene, seq.poses[0], seq.poses[1], m.src), axis=1)
    e = e[np.isfinite(e)]
    mf = motion_flow(seq.images, "rotation", "rot", step=16.0)
    hops = []
    for c in mf.curves:
        if c.hops:
            _, d = cam.unproject(c.pixels[:-1])
            hops.append(np.linalg.norm(c.pixels[1:] - cam.project(d @ rotation_about(AXIS, -ANGLE).T), axis=1))
    h = np.concatenate(hops)
    axis_px = cam.project(AXIS[None] / np.linalg.norm(AXIS))[0]
    theta = f"{100 * (mf.theta / ANGLE - 1):+.3f}" if mf.theta else "—"
    centre = f"{np.linalg.norm(mf.centre - axis_px):.2f}" if mf.centre is not None else "—"
    closed = sum(c.closed for c in mf.curves)
    return (f"| {kind} | {noise:g} | {np.median(e):.3f} / {np.percentile(e, 95):.3f} | "
            f"{np.median(h):.3f} / {np.percentile(h, 95):.3f} | {closed} / {len(mf.curves)} | {theta} | {centre} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--noise", type=float, nargs="+", default=[0.0, 2.0, 4.0], help="image noise, grey levels")
    args = ap.parse_args()
    scene = TexturedScene(seed=5)
    speed_table(scene)
    print()
    print("| camera | noise | DIS error px, median / 95 % | hop error px, median / 95 % | closed / curves "
          "| Θ error % | centre error px |")
    print("|---|---|---|---|---|---|---|")
    for kind in TYPES:
        for noise in args.noise:
            print(accuracy_row(kind, scene, noise))


if __name__ == "__main__":
    main()
