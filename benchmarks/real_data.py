"""Every model on the real image sets of ../shared/data, with OpenCV's RMS beside it.

For each set with a chessboard: detect with Raycal, fit every model (compare_models:
RMS, cross-validation RMS, recommended model), and calibrate the same detections
with ``cv2.calibrateCamera`` (pinhole) and ``cv2.fisheye.calibrate``. OpenCV's
returned RMS is the same pixel-distance RMS as ours. Prints markdown tables.

    python benchmarks/real_data.py [--sets ros_fisheye_mono_8x6,...] [--models ...] [--no-cv]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from core.calib.compare import MODELS, compare_models
from core.targets import detect_images, parse_target
from core.targets.imageio import IMAGE_SUFFIXES

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
SETS = {  # name: board (inner corners), as the sets' READMEs give them
    "ros_fisheye_mono_8x6": "chessboard:8x6:1",
    "ccalib_omnidir_catadioptric": "chessboard:9x6:1",
    "ocamcalib_fisheye190": "chessboard:7x6:1",
    "ocamcalib_kaidan_catadioptric": "chessboard:11x7:1",
    "ocamcalib_ladybug_wide": "chessboard:8x5:1",
    "ocamcalib_mei_catadioptric": "chessboard:8x6:1",
    "urban_fisheye1": "chessboard:8x6:1",
    "urban_fisheye2": "chessboard:8x6:1",
}


def opencv_rms(ms):
    """(pinhole RMS, fisheye RMS) of OpenCV on the same detections (NaN on failure)."""
    objs, imgs = [], []
    for im in ms.accepted():
        px, X = im.active()
        objs.append(X.astype(np.float32))
        imgs.append(px.astype(np.float32))
    size = tuple(ms.image_size)
    try:
        pin = cv2.calibrateCamera(objs, imgs, size, None, None)[0]
    except cv2.error:
        pin = float("nan")
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    fish = float("nan")
    # OpenCV's own initialisation first, then (where it fails, as OpenCV 5 often does on
    # wide views) an equidistant guess: focal = image height / π, centre of the image
    w, h = size
    K0 = np.array([[h / np.pi, 0, (w - 1) / 2], [0, h / np.pi, (h - 1) / 2], [0, 0, 1]])
    for K, extra in ((np.eye(3), 0), (K0, cv2.fisheye.CALIB_USE_INTRINSIC_GUESS)):
        try:
            fish = cv2.fisheye.calibrate([o[:, None] for o in objs], [i[:, None] for i in imgs],
                                         size, K, np.zeros(4), flags=flags | extra)[0]
            break
        except cv2.error:
            continue
    return pin, fish


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--models", default=",".join(MODELS))
    ap.add_argument("--no-cv", action="store_true")
    a = ap.parse_args()
    summary = []
    for name in a.sets.split(","):
        folder = DATA / name / "images"
        paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        t0 = time.perf_counter()
        ms = detect_images(paths, parse_target(SETS[name]))
        t_det = time.perf_counter() - t0
        n_ok = len(ms.accepted())
        pin, fish = opencv_rms(ms)
        cmp = compare_models(ms, tuple(a.models.split(",")), cv=not a.no_cv)
        print(f"\n### {name}: {n_ok}/{len(paths)} boards detected in {t_det:.1f} s, "
              f"image {ms.image_size[0]}×{ms.image_size[1]}\n")
        print("| model | kind | RMS px | median px | p95 px | CV RMS px | CV coverage | "
              "failed folds | params | time s |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for r in cmp.rows:
            mark = " ★" if r["model"] == cmp.recommended else ""
            cover, nf = r.get("cv_coverage", float("nan")), r.get("cv_failed_folds", "")
            print(f"| {r['model']}{mark} | {r['kind']} | {r['rms_px']:.3f} | {r['median_px']:.3f} | "
                  f"{r['p95_px']:.3f} | {r['cv_rms_px']:.3f} | {cover:.1%} | {nf} | "
                  f"{r['n_params']} | {r['time_s']:.1f} |")
        print(f"| OpenCV calibrateCamera | central | {pin:.3f} | | | | | | | |")
        print(f"| OpenCV fisheye.calibrate | central | {fish:.3f} | | | | | | | |")
        for m, why in cmp.failed.items():
            print(f"\n{m} failed: {why}")
        print(f"\nrecommended: {cmp.recommended} — {cmp.reason}")
        summary.append((name, n_ok, len(paths), cmp.recommended, pin, fish))
    print("\n| set | boards | recommended | OpenCV pinhole RMS | OpenCV fisheye RMS |")
    print("|---|---|---|---|---|")
    for name, n_ok, n, rec, pin, fish in summary:
        print(f"| {name} | {n_ok}/{n} | {rec} | {pin:.3f} | {fish:.3f} |")


if __name__ == "__main__":
    main()
