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
3. Semi-real: a real fisheye image (ros_fisheye_mono_8x6/left-0003, 800×503) re-rendered
   through its reference calibration (reference/ost.yaml as a Kannala–Brandt model) under
   pure rotations (core.sim.textured.rotation_resample; 4 frames, 2π/60.7 per frame) and
   translations seen on a plane z = 2 (plane_translation_resample; 3 frames): Θ, the
   centre pixel and the focus of expansion against the truth of that model.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from core.geometry import rotation_about
from core.models import FisheyeModel
from core.selfcal.flow import motion_flow
from core.selfcal.matching import dis_matches, two_way_flow
from core.sim import make_camera
from core.sim.textured import (Motion, TexturedScene, plane_translation_resample, render_sequence,
                               rotation_resample, true_matches)

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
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


def semi_real() -> None:
    img = cv2.imread(str(DATA / "ros_fisheye_mono_8x6" / "images" / "left-0003.png"), cv2.IMREAD_GRAYSCALE)
    if img is None:
        print("semi-real: ros_fisheye_mono_8x6 not found under", DATA)
        return
    model = FisheyeModel(fx=290.050152, fy=289.392837, cx=399.938345, cy=273.885669, k1=-0.030464,
                         k2=-0.019695, k3=0.002098, k4=0.001030, image_size=(800, 503),
                         theta_max=np.radians(95))            # reference/ost.yaml
    axis, angle = np.array([0.05, 0.1, 1.0]), 2 * np.pi / 60.7
    frames = [rotation_resample(model, img, rotation_about(axis, k * angle)) for k in range(4)]
    rot = motion_flow(frames, "rotation", "rot", step=20.0)
    t = np.array([0.3, 0.1, 0.0])
    frames = [plane_translation_resample(model, img, ((0, 0, 1), 2.0), 0.1 * k * t) for k in range(3)]
    tra = motion_flow(frames, "translation", "tra", step=20.0)
    print("| semi-real | curves (closed) | Θ error % | centre / FOE error px |")
    print("|---|---|---|---|")
    theta = f"{100 * (rot.theta / angle - 1):+.3f}" if rot.theta else "—"
    for name, mf, truth, extra in (("rotation", rot, axis, theta), ("translation", tra, t, "—")):
        err = np.linalg.norm(mf.centre - model.project(truth[None])[0]) if mf.centre is not None else np.nan
        print(f"| {name} | {len(mf.curves)} ({sum(c.closed for c in mf.curves)}) | {extra} | {err:.2f} |")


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
    print()
    semi_real()


if __name__ == "__main__":
    main()
