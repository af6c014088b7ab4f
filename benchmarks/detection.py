"""Detection benchmark: Raycal against a plain single-threaded OpenCV loop.

    .venv/bin/python benchmarks/detection.py [--views 12] [--workers N]

Prints markdown tables:

1. the real image sets of ../shared/data (boards from their READMEs): images per
   second and boards found, Raycal (``detect_images``, all cores) against the loop
   every OpenCV tutorial shows (``findChessboardCorners`` + ``cornerSubPix``, one
   thread), and which Raycal strategy found each board;
2. simulator renders with known corners (pinhole, fisheye beyond 180°, catadioptric,
   boards near the rim of a 220° fisheye, a ray-traced spherical mirror), board fully
   visible: detection rate and corner error of the plain loop, of Raycal without
   fallbacks (classic detector + adaptive ``cornerSubPix``) and of full Raycal.
"""
from __future__ import annotations

import argparse
import collections
import os
import time
from pathlib import Path

import cv2
import numpy as np

from core.models import FisheyeModel
from core.sim import make_camera
from core.sim.render import board_corners, direction, facing_pose, render_board
from core.targets import DetectOptions, detect_image, detect_images, parse_target

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
if not DATA.is_dir():
    DATA = Path("/work/shared/data")
REAL = {
    "ccalib_omnidir_catadioptric": (9, 6), "ocamcalib_fisheye190": (7, 6),
    "ocamcalib_kaidan_catadioptric": (11, 7), "ocamcalib_ladybug_wide": (8, 5),
    "ocamcalib_mei_catadioptric": (8, 6), "ros_fisheye_mono_8x6": (8, 6),
    "urban_fisheye1": (8, 6), "urban_fisheye2": (8, 6),
}
BOARD = "chessboard:9x6:0.25"
RENDERED = {
    # name: (camera, polar angle range of the board centre (deg), distance range,
    #        tilt (deg), the optics mirror the image)
    "pinhole": (make_camera("pinhole", (640, 480), seed=1), (0, 20), (4.0, 7.0), 35, False),
    "fisheye 200°": (make_camera("fisheye", (640, 480), seed=1, fov_deg=200), (0, 98),
                     (2.0, 4.5), 35, False),
    "catadioptric (parabolic, unified ξ=1)": (make_camera("parabolic", (640, 480), seed=1),
                                              (40, 108), (2.0, 4.5), 35, False),
    "fisheye 220°, boards near the rim": (
        FisheyeModel(fx=150, fy=150, cx=319.5, cy=319.5, theta_max=np.radians(110),
                     image_size=(640, 640)), (85, 108), (1.2, 2.2), 40, False),
    "spherical mirror (non-central, ray-traced)": (
        make_camera("spherical", (640, 480), seed=1), (100, 180), (1.5, 4.0), 30, True),
}


def plain_opencv(gray, size):
    """The tutorial loop: (C*R, 2) corners or None."""
    ok, c = cv2.findChessboardCorners(
        gray, size, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    c = cv2.cornerSubPix(gray, c, (5, 5), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01))
    return c.reshape(-1, 2).astype(float)


def real_table(workers):
    rows, methods_all = [], collections.Counter()
    tot = collections.Counter()
    for folder, size in REAL.items():
        paths = sorted((DATA / folder / "images").iterdir())
        cv2.setNumThreads(1)
        t0 = time.perf_counter()
        n_cv = sum(plain_opencv(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), size) is not None
                   for p in paths)
        t_cv = time.perf_counter() - t0
        cv2.setNumThreads(-1)
        t0 = time.perf_counter()
        ms = detect_images(paths, parse_target(f"chessboard:{size[0]}x{size[1]}:1"),
                           workers=workers)
        t_rc = time.perf_counter() - t0
        ok = [im for im in ms.images.values() if im.detection == "ok"]
        meth = collections.Counter(im.quality["method"] for im in ok)
        methods_all.update(meth)
        n = len(paths)
        tot.update({"n": n, "cv": n_cv, "rc": len(ok), "t_cv": t_cv, "t_rc": t_rc})
        rows.append(f"| {folder} | {size[0]}x{size[1]} | {n} | {n_cv} ({100 * n_cv / n:.0f} %) "
                    f"| {n / t_cv:.1f} | {len(ok)} ({100 * len(ok) / n:.0f} %) | {n / t_rc:.1f} "
                    f"| {', '.join(f'{k} {v}' for k, v in sorted(meth.items()))} |")
    print(f"### Real image sets (Raycal with {workers} worker processes; OpenCV loop single-threaded)\n")
    print("| set | board | images | OpenCV found | OpenCV img/s | Raycal found | Raycal img/s "
          "| Raycal strategy that found it |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(r)
    print(f"| **all** | | {tot['n']} | {tot['cv']} ({100 * tot['cv'] / tot['n']:.0f} %) | "
          f"{tot['n'] / tot['t_cv']:.1f} | {tot['rc']} ({100 * tot['rc'] / tot['n']:.0f} %) | "
          f"{tot['n'] / tot['t_rc']:.1f} | "
          f"{', '.join(f'{k} {v}' for k, v in sorted(methods_all.items()))} |\n")


def rendered_views(cam, angles, dists, tilt, board, n, seed):
    rng = np.random.default_rng(seed)
    w, h = cam.image_size
    out = []
    while len(out) < n:
        R, t = facing_pose(board, direction(rng.uniform(*angles), rng.uniform(0, 360)),
                           rng.uniform(*dists), rng.uniform(-tilt, tilt, 3))
        tc = board_corners(cam, R, t, board)
        if (np.isnan(tc).any() or tc.min() < 6 or tc[:, 0].max() > w - 7
                or tc[:, 1].max() > h - 7):
            continue
        out.append((render_board(cam, R, t, board)[0], tc))
    return out


def rendered_table(n_views):
    board = parse_target(BOARD)
    print(f"### Rendered views, board fully visible ({n_views} per camera, noise-free, "
          f"single thread)\n")
    print("| camera | detector | found | median err px | p95 err px | img/s | strategies |")
    print("|---|---|---|---|---|---|---|")
    for name, (cam, angles, dists, tilt, mirrored) in RENDERED.items():
        views = rendered_views(cam, angles, dists, tilt, board, n_views, seed=21)
        for label, run in (
                ("plain OpenCV loop", lambda g: (plain_opencv(g, (9, 6)), "classic")),
                ("Raycal, no fallbacks", lambda g: _rc(g, board, DetectOptions(
                    fallbacks=False, mirrored=mirrored))),
                ("Raycal", lambda g: _rc(g, board, DetectOptions(mirrored=mirrored)))):
            errs, meth = [], collections.Counter()
            t0 = time.perf_counter()
            for img, tc in views:
                px, m = run(img)
                if px is None:
                    continue
                meth[m] += 1
                if label.startswith("plain"):   # OpenCV's order: best of the grid's flips
                    g = px.reshape(6, 9, 2)
                    errs.append(min((np.linalg.norm(f.reshape(-1, 2) - tc, axis=1) for f in
                                     (g, g[::-1], g[:, ::-1], g[::-1, ::-1])), key=np.median))
                else:                           # Raycal's ids must match the truth as they are
                    errs.append(np.linalg.norm(px - tc, axis=1))
            dt = time.perf_counter() - t0
            e = np.concatenate(errs) if errs else np.array([np.nan])
            print(f"| {name} | {label} | {len(errs)}/{len(views)} | {np.median(e):.3f} | "
                  f"{np.percentile(e, 95):.3f} | {len(views) / dt:.1f} | "
                  f"{', '.join(f'{k} {v}' for k, v in sorted(meth.items()))} |")
    print()


def _rc(gray, board, opts):
    im = detect_image(gray, board, opts)
    if im.detection != "ok":
        return None, ""
    return im.pixels, im.quality["method"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=12, help="rendered views per camera")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--skip-rendered", action="store_true")
    a = ap.parse_args()
    print(f"OpenCV {cv2.__version__}, {os.cpu_count()} cores\n")
    if not a.skip_real and DATA.is_dir():
        real_table(a.workers)
    if not a.skip_rendered:
        rendered_table(a.views)


if __name__ == "__main__":
    main()
