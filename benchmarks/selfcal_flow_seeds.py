"""Robustness of self-calibration from rendered images (issue #15): the end-to-end row of
benchmarks/selfcal.py §4 (a 200° fisheye at 320×240, rotations of 4° and 5° about axes 20°
apart and a translation, 5 frames each, a textured room) over several scene and camera
seeds; prints a markdown table (ray RMS / median / max after the best rotation, α, time)
with the mean and the worst RMS.

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/selfcal_flow_seeds.py [--seeds 1 2 3 4]
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from core.errors import RaycalError
from core.geometry import unit
from core.selfcal import self_calibrate_flow
from core.selfcal.flow import motion_flows
from core.sim import make_camera
from core.sim.flow_truth import ray_errors
from core.sim.textured import Motion, TexturedScene, render_sequence


def _axes(alpha: float):
    a1 = unit(np.array([math.sin(-alpha / 2), 0.02, math.cos(alpha / 2)]))
    a2 = unit(np.array([math.sin(alpha / 2), 0.0, math.cos(alpha / 2)]))
    return a1, a2, unit(np.cross(a1, (0.0, 1.0, 0.0)))


def run(seed: int) -> tuple[float, float, float, float, int] | str:
    """(RMS °, median °, max °, α °, rays) of one seed (scene seed, camera seed − 1), or
    the refusal."""
    cam = make_camera("fisheye", (320, 240), seed - 1)
    a1, a2, t = _axes(math.radians(20))
    scene = TexturedScene(seed=seed)
    motions = {"rot1": Motion.rotation(a1, math.radians(4)), "rot2": Motion.rotation(a2, math.radians(5)),
               "trans": Motion.translation(t, 0.03)}
    seqs = [(render_sequence(cam, scene, m, 5).images, "rotation" if k.startswith("rot") else "translation", k)
            for k, m in motions.items()]
    try:
        res = self_calibrate_flow(motion_flows(seqs, step=16.0), cam.image_size)
    except RaycalError as e:
        return f"refused: {e}"
    err = np.degrees(ray_errors(cam, res.pixels, res.directions))
    err = err[np.isfinite(err)]
    return (float(np.sqrt(np.mean(err ** 2))), float(np.median(err)), float(err.max()),
            float(np.degrees(res.alpha)), len(err))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    args = ap.parse_args()
    print("| seed | rays | RMS ° | median ° | max ° | α ° (true 20) | time s |")
    print("|---|---|---|---|---|---|---|")
    rms = []
    for s in args.seeds:
        t0 = time.perf_counter()
        r = run(s)
        if isinstance(r, str):
            print(f"| {s} | {r} | | | | | {time.perf_counter() - t0:.0f} |", flush=True)
            rms.append(np.inf)
            continue
        rms.append(r[0])
        print(f"| {s} | {r[4]} | {r[0]:.2f} | {r[1]:.2f} | {r[2]:.1f} | {r[3]:.2f} | "
              f"{time.perf_counter() - t0:.0f} |", flush=True)
    print(f"\nRMS over {len(rms)} seeds: mean {np.mean(rms):.2f}°, worst {np.max(rms):.2f}°")


if __name__ == "__main__":
    main()
