"""Raycal's parametric calibration against OpenCV on the same simulated data.

Pinhole data → ``cv2.calibrateCamera`` vs ``calibrate_parametric(..., "pinhole")``;
fisheye data (a 170° Kannala–Brandt camera, so that OpenCV's fisheye model applies)
→ ``cv2.fisheye.calibrate`` vs ``calibrate_parametric(..., "fisheye")``. σ = 0.5 px.
Prints RMS (pixel distance, both), the focal error against the truth and the time ratio.

    python benchmarks/parametric_vs_opencv.py [--grids 5,10,20,40]
"""
from __future__ import annotations

import argparse
import time

import cv2
import numpy as np

from core.calib.parametric import calibrate_parametric
from core.matches import ImageMatches, MatchSet
from core.sim import make_camera, planar_grid, random_poses


def scene(cam, n, noise, seed):
    """n boards fully in view and in front (θ < 75°, where OpenCV's fisheye initialises)."""
    ids, X = planar_grid(9, 6, 0.1)
    R, t = random_poses(cam, X, 4 * n, seed=seed, min_visible=1.0, max_tries=4000)
    rng = np.random.default_rng(seed)
    ms = MatchSet(target="sim", image_size=cam.image_size)
    for k in range(len(R)):
        Y = X @ R[k].T + t[k]
        if (Y[:, 2] < np.cos(np.radians(75)) * np.linalg.norm(Y, axis=1)).any():
            continue
        q = cam.project(Y) + noise * rng.standard_normal((len(X), 2))
        ms.add_image(ImageMatches.new(f"g{k:03d}", q, ids, X))
        if len(ms) == n:
            break
    return ms


def opencv(ms, fisheye):
    objs = [im.points.astype(np.float32) for im in ms.images.values()]
    imgs = [im.pixels.astype(np.float32) for im in ms.images.values()]
    t0 = time.perf_counter()
    if fisheye:
        # OpenCV 5's fisheye initialisation needs an intrinsic guess here: the
        # equidistant focal of the image and its centre
        w, h = ms.image_size
        K0 = np.array([[h / np.pi, 0, (w - 1) / 2], [0, h / np.pi, (h - 1) / 2], [0, 0, 1]])
        flags = (cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
                 | cv2.fisheye.CALIB_USE_INTRINSIC_GUESS)
        rms, K, *_ = cv2.fisheye.calibrate([o[:, None] for o in objs], [i[:, None] for i in imgs],
                                           ms.image_size, K0, np.zeros(4), flags=flags)
    else:
        rms, K, *_ = cv2.calibrateCamera(objs, imgs, ms.image_size, None, None)
    return rms, K[0, 0], time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--grids", default="5,10,20,40")
    a = ap.parse_args()
    print("| data | grids | OpenCV RMS px | Raycal RMS px | OpenCV fx err px | Raycal fx err px "
          "| OpenCV s | Raycal s | time ratio |")
    print("|---|---|---|---|---|---|---|---|---|")
    for kind in ("pinhole", "fisheye"):
        cam = make_camera(kind, seed=1, **({"fov_deg": 170.0} if kind == "fisheye" else {}))
        for n in map(int, a.grids.split(",")):
            ms = scene(cam, n, 0.5, seed=n)
            rms_cv, f_cv, t_cv = opencv(ms, kind == "fisheye")
            t0 = time.perf_counter()
            cal = calibrate_parametric(ms, kind)
            t_rc = time.perf_counter() - t0
            print(f"| {kind} | {n} | {rms_cv:.4f} | {cal.rms_px():.4f} | {abs(f_cv - cam.fx):.3f} | "
                  f"{abs(cal.model.fx - cam.fx):.3f} | {t_cv:.3f} | {t_rc:.3f} | {t_rc / t_cv:.1f} |")


if __name__ == "__main__":
    main()
