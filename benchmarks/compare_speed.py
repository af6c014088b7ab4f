"""Speed of the model comparison (`raycal compare`): 5-fold cross-validation of every model.

Sets: ros_fisheye_mono_8x6 (24 real 8×6 chessboard images of ../shared/data, detected once
per run), its first 13 images, and a simulated 46-image 8×6 fisheye set (core.sim). There
is no real 13-image 9×6 pinhole set here: the 13-image subset stands for it.

For each set: ``compare_models`` with 1 worker (this process) and with all cores
(worker processes), wall times; per model and per fold the calibration and test-pose
CPU seconds of the 1-worker run (the cost of each item, whatever else the shared
machine runs); and OpenCV's own 5-fold loop on the same corners and folds
(cv2.calibrateCamera / cv2.fisheye.calibrate on the training images, solvePnP on each
test image; OpenCV and BLAS on one thread, as in each Raycal worker), the reference of
the same run. On a busy machine the multi-worker wall says little: the last table also
gives the wall an idle machine would take, the pool's schedule of the items' CPU seconds
(:func:`idle_wall`). Markdown on stdout.

    python benchmarks/compare_speed.py [--sets ros24,ros13,sim46] [--models pinhole,...]
                                       [--workers 1,2]

--models defaults to the models ``raycal compare`` fits by default
(:func:`core.calib.compare.applicable_models`: not the smooth line models).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from core.calib.compare import (COST_ORDER, FOLDS, applicable_models, compare_models,
                                fold_split)
from core.pool import default_workers, one_thread
from core.sim.scenes import sparse_scene
from core.targets import detect_images, parse_target
from core.targets.imageio import IMAGE_SUFFIXES

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
if not DATA.is_dir():                  # a worktree elsewhere
    DATA = Path("/work/shared/data")
REAL = "ros_fisheye_mono_8x6"


def real_set(n_images: int | None, cache: dict):
    """The real set's matches (detected once per run), its first ``n_images`` images."""
    if "ms" not in cache:
        folder = DATA / REAL / "images"
        paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        cache["ms"] = detect_images(paths, parse_target("chessboard:8x6:1"))
    ms = cache["ms"].copy()
    for iid in ms.ids()[n_images or len(ms):]:
        del ms.images[iid]
    return ms


def sim_set():
    return sparse_scene("fisheye", K=46, seed=4, noise_px=0.3, cols=8, rows=6,
                        size=(800, 503))[0]


def _corners(ms, ids):
    objs = [ms[i].active()[1].astype(np.float64)[:, None] for i in ids]
    imgs = [ms[i].active()[0].astype(np.float64)[:, None] for i in ids]
    return objs, imgs


def fisheye_calibrate(objs, imgs, size):
    """cv2.fisheye.calibrate → (K, D): OpenCV's own start, then where it fails (as OpenCV
    5 often does on wide views) an equidistant guess (focal = height / π, centred)."""
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    w, h = size
    K0 = np.array([[h / np.pi, 0, (w - 1) / 2], [0, h / np.pi, (h - 1) / 2], [0, 0, 1]])
    try:
        return cv2.fisheye.calibrate(objs, imgs, size, np.eye(3), np.zeros(4), flags=flags)[1:3]
    except cv2.error:
        return cv2.fisheye.calibrate(objs, imgs, size, K0, np.zeros(4),
                                     flags=flags | cv2.fisheye.CALIB_USE_INTRINSIC_GUESS)[1:3]


def opencv_cv(ms, model: str) -> tuple[float, float, float]:
    """OpenCV's 5-fold loop → (calibration, test-pose CPU s, CV RMS px over every test
    corner, none rejected); NaN RMS on failure."""
    ids = sorted(im.image_id for im in ms.accepted())
    size, t_cal, t_test, sq, n = tuple(ms.image_size), 0.0, 0.0, 0.0, 0
    for f in range(FOLDS):
        test, train = fold_split(ids, FOLDS, f)
        objs, imgs = _corners(ms, train)
        t0 = time.thread_time()
        try:
            if model == "pinhole":
                K, dist = cv2.calibrateCamera([o.astype(np.float32) for o in objs],
                                              [i.astype(np.float32) for i in imgs],
                                              size, None, None)[1:3]
            else:
                K, dist = fisheye_calibrate(objs, imgs, size)
        except cv2.error:              # OpenCV failed this fold: no CV figure
            return t_cal + time.thread_time() - t0, t_test, float("nan")
        t1 = time.thread_time()
        for o, i in zip(*_corners(ms, test)):
            if model == "pinhole":
                _, rv, tv = cv2.solvePnP(o, i, K, dist)
                q = cv2.projectPoints(o, rv, tv, K, dist)[0]
            else:
                _, rv, tv = cv2.fisheye.solvePnP(o, i, K, dist)
                q = cv2.fisheye.projectPoints(o, rv, tv, K, dist)[0]
            sq += float(np.sum((q - i) ** 2))
            n += len(o)
        t_cal, t_test = t_cal + t1 - t0, t_test + time.thread_time() - t1
    return t_cal, t_test, float(np.sqrt(sq / max(n, 1)))


def idle_wall(cmp, models, n: int) -> float:
    """The wall time of the comparison on ``n`` idle cores if each item took its CPU
    seconds (1-worker run): the pool's list schedule of the items in compare_models'
    submission order (each item to the first free worker)."""
    items = []
    for m in sorted(models, key=lambda m: COST_ORDER.index(m) if m in COST_ORDER else -1):
        tm = cmp.timings.get(m)
        if tm is not None:
            items += [tm["fit_s"]] + [c + t for c, t in tm["folds_s"]]
    free = [0.0] * n
    for c in items:
        k = int(np.argmin(free))
        free[k] += c
    return max(free)


def timed_compare(ms, models, workers):
    t0 = time.perf_counter()
    cmp = compare_models(ms, models, workers=workers)
    return cmp, time.perf_counter() - t0


def report(name, ms, models, workers):
    runs = {w: timed_compare(ms, models, w) for w in workers}
    cmp = runs[min(workers)][0]
    print(f"\n### {name}: {len(ms.accepted())} images, {ms.n_observations()} corners, "
          f"{default_workers()} cores\n")
    print("| model | fit CPU s | " + " | ".join(f"fold {f + 1} cal / test CPU s"
                                                for f in range(FOLDS))
          + " | CV total CPU s | CV RMS px | coverage |")
    print("|---|---|" + "---|" * FOLDS + "---|---|---|")
    rows = {r["model"]: r for r in cmp.rows}
    for m in models:
        tm = cmp.timings.get(m)
        if tm is None:
            print(f"| {m} | failed: {cmp.failed.get(m, '?')} |" + " |" * (FOLDS + 3))
            continue
        folds = " | ".join(f"{c:.2f} / {t:.2f}" for c, t in tm["folds_s"])
        total = sum(c + t for c, t in tm["folds_s"])
        print(f"| {m} | {tm['fit_s']:.2f} | {folds} | {total:.1f} | "
              f"{rows[m]['cv_rms_px']:.4f} | {rows[m]['cv_coverage']:.4f} |")
    ref = {m: opencv_cv(ms, m) for m in ("pinhole", "fisheye")}
    for m, (c, t, rms) in ref.items():
        print(f"| OpenCV {m} (5-fold loop) | – | " + " | ".join("" for _ in range(FOLDS))
              + f" | {c + t:.2f} (cal {c:.2f}, test {t:.2f}) | "
              + (f"{rms:.4f} | |" if np.isfinite(rms) else "failed (cv2.error) | |"))
    opencv = sum(c + t for c, t, _ in ref.values())
    cpu = sum(tm["fit_s"] + sum(c + t for c, t in tm["folds_s"]) for tm in cmp.timings.values())
    print(f"\nCPU: every item {cpu:.1f} s, OpenCV's two 5-fold loops {opencv:.2f} s "
          f"(× {cpu / opencv:.0f})\n")
    print("| workers | wall s | × the 1-worker wall | idle-machine wall from the items' CPU s |"
          "\n|---|---|---|---|")
    for w, (_, wall) in runs.items():
        print(f"| {w} | {wall:.1f} | {wall / runs[min(workers)][1]:.2f} | "
              f"{idle_wall(cmp, models, w):.1f} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="ros13,ros24,sim46")
    ap.add_argument("--models", default="", help="default: raycal compare's")
    ap.add_argument("--workers", default=f"1,{default_workers()}")
    a = ap.parse_args()
    named = tuple(m for m in a.models.split(",") if m)
    workers = sorted({int(w) for w in a.workers.split(",")})
    cache: dict = {}
    cv2.setNumThreads(1)               # OpenCV's loop on one core, as each Raycal worker
    one_thread()
    print("# Model comparison speed (5-fold cross-validation)")
    for s in a.sets.split(","):
        ms = {"ros13": lambda: real_set(13, cache), "ros24": lambda: real_set(None, cache),
              "sim46": sim_set}[s]()
        report({"ros13": f"{REAL}, first 13 images", "ros24": REAL,
                "sim46": "simulated fisheye, 46 images 8×6 (σ 0.3 px)"}[s], ms,
               named or applicable_models(ms), workers)


if __name__ == "__main__":
    main()
