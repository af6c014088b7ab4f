"""Perspective-view synthesis speed: map build and remap, Raycal vs OpenCV's fisheye tools.

    .venv/bin/python benchmarks/synthesis.py [--repeat 5]

One Kannala–Brandt fisheye (1280×960 source image, k1..k4 ≠ 0) and a 90° pinhole
view at 640×480, 1280×720 and 1920×1080. For each size: the time to build the
remap table with ``core.synth.perspective_map`` (default: nodes every 8 px,
Catmull–Rom between, refined where rough; and ``step=1``, every pixel projected),
the same for a generic model of that fisheye (projected through its inverse table,
built on its first projection; also a quick preview, nodes every 32 px without
refinement), and
``cv2.fisheye.initUndistortRectifyMap``; the time of one bilinear ``cv2.remap`` of a
colour image with each map; and the largest differences (px) between Raycal's map
and OpenCV's, between the step-8 and every-pixel maps, and between the generic
model's map and the fisheye's exact map of the same view. Times are the best of
``--repeat`` runs, in milliseconds (wall clock, and for the two map builders also
process CPU time, which a busy machine inflates less); the generic model's one-off
inverse table (:mod:`core.models._inverse`) is timed apart.
"""
from __future__ import annotations

import argparse
import math
import os
import time

import cv2
import numpy as np

from core.models import FisheyeModel, GenericModel
from core.synth import PinholeView, camera_frame, perspective_map

SIZES = ((640, 480), (1280, 720), (1920, 1080))


CPU = {}


def best(fn, repeat: int) -> tuple[float, object]:
    """(best wall-clock ms, result); the best CPU ms of the same runs goes to CPU[fn]."""
    out, times, cpu = None, [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    CPU[fn] = 1e3 * min(cpu)
    return 1e3 * min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    model = FisheyeModel(fx=330.0, fy=331.0, cx=641.3, cy=478.2, k1=0.02, k2=-0.004,
                         k3=0.0008, k4=-0.0001, image_size=(1280, 960))
    uu, vv = np.meshgrid(np.arange(0, 1280, 8.0), np.arange(0, 960, 8.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = model.unproject(px)
    k = np.isfinite(d).all(axis=1)
    generic = GenericModel(px[k], o[k], d[k], image_size=(1280, 960), kind="central",
                           center=np.zeros(3))
    generic.unproject(px[:10])                       # build its interpolator once
    t0 = time.perf_counter()
    generic.project(np.array([[0.0, 0.0, 1.0]]))     # its inverse table, built once
    t_table = 1e3 * (time.perf_counter() - t0)
    image = np.random.default_rng(0).integers(0, 256, (960, 1280, 3), dtype=np.uint8)
    K, D = model.camera_matrix(), model.dist_coeffs()
    # the generic model's camera frame has z along the ray of the image centre (not
    # the principal point's): the same view of the fisheye is rotated by its axes
    _, Rc = camera_frame(generic)
    rows = []
    for size in SIZES:
        view = PinholeView.make(size, fov=90)
        fast = lambda: perspective_map(model, view, cache=None)          # noqa: E731
        t_fast, table = best(fast, args.repeat)
        t_exact, exact = best(lambda: perspective_map(model, view, step=1, cache=None),
                              args.repeat)
        t_gen, gtable = best(lambda: perspective_map(generic, view, cache=None),
                             max(1, args.repeat // 2))
        t_prev, _ = best(lambda: perspective_map(generic, view, step=32, tol=math.inf,
                                                 cache=None), args.repeat)
        init = lambda: cv2.fisheye.initUndistortRectifyMap(                 # noqa: E731
            K, D, np.eye(3), view.K, size, cv2.CV_32FC1)
        t_cv, (mx, my) = best(init, args.repeat)
        t_rr, _ = best(lambda: table.apply(image, "bilinear"), args.repeat)
        t_rc, _ = best(lambda: cv2.remap(image, mx, my, cv2.INTER_LINEAR), args.repeat)
        v = exact.valid
        d_cv = max(np.abs(table.map_x - mx)[v].max(), np.abs(table.map_y - my)[v].max())
        d_ex = max(np.abs(table.map_x - exact.map_x)[v].max(),
                   np.abs(table.map_y - exact.map_y)[v].max())
        same = perspective_map(model, PinholeView(view.size, view.fx, view.fy, view.cx, view.cy,
                                                  tuple(map(tuple, Rc @ view.rotation))),
                               step=1, cache=None)
        vg = same.valid & gtable.valid
        d_gen = max(np.abs(gtable.map_x - same.map_x)[vg].max(),
                    np.abs(gtable.map_y - same.map_y)[vg].max())
        rows.append((f"{size[0]}×{size[1]}", t_fast, CPU[fast], t_exact, t_gen, t_prev, t_cv,
                     CPU[init], t_rr, t_rc, d_cv, d_ex, d_gen))
    print("| output | Raycal map, fisheye (step 8) ms | same, CPU ms | Raycal map, every px ms "
          "| generic model map (step 8) ms | generic preview (step 32) ms "
          "| cv2.fisheye.initUndistortRectifyMap ms | same, CPU ms | Raycal remap ms "
          "| cv2.remap ms | max Δ vs OpenCV map px | max Δ step 8 vs every px "
          "| max Δ generic vs fisheye px |")
    print("|" + "---|" * 13)
    for r in rows:
        print("| " + " | ".join([r[0]] + [f"{x:.1f}" for x in r[1:10]]
                                + [f"{x:.2g}" for x in r[10:]]) + " |")
    print(f"\nGeneric model: its inverse table (built once, then cached) took {t_table:.0f} ms. "
          f"Load average while measuring: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
          "(wall-clock times grow with it).")


if __name__ == "__main__":
    main()
