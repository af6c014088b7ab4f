"""Detection benchmark: Raycal's corners against OpenCV's (speed, accuracy, boards found).

    .venv/bin/python benchmarks/detection.py [--views 6] [--workers N] [--repeats R]
                                             [--sets a,b] [--skip-speed] [--skip-accuracy]
                                             [--skip-rendered]

Prints markdown tables:

1. speed on the real image sets of ../shared/data (boards from their READMEs; the
   random-pattern set ccalib_multicam_randompattern has no chessboard and is left out):
   boards found and images per second (decoding included) of the plain one-process
   OpenCV loop — ``findChessboardCorners`` + ``cornerSubPix`` or
   ``findChessboardCornersSB``, whichever finds more boards (the faster on a tie),
   OpenCV's default threads — and of Raycal (``detect_images``) with 1 and ``--workers``
   processes, with the ratio of Raycal's images per second to the loop's. Not counted:
   process start and imports (either side) and the start of Raycal's worker processes,
   started once before and kept (the GUI starts them ahead of a run; ``raycal detect``
   pays for them, about a second, at its start — the figure is printed);
2. accuracy on the real sets, on the images both Raycal and :func:`sb_loop` find:
   in-sample and 5-fold cross-validated RMS of the same OpenCV model
   (``cv2.fisheye.calibrate`` with RECOMPUTE_EXTRINSIC | FIX_SKEW, or
   ``cv2.calibrateCamera`` for the narrow lens) and of Raycal's recommended model
   (``compare_models`` on Raycal's corners), fitted on each corner set ("diverged"
   where OpenCV's fit ends above :data:`DIVERGED_PX`: its model does not fit the lens);
3. simulator renders with known corners (pinhole, fisheye beyond 180°, catadioptric;
   clean, blurred, noisy), board fully visible: boards found, corner error RMS and
   p99 of each detector (Raycal also on its stable corners: calibration leaves the
   unstable ones out), and Raycal's RMS over SB's on the views SB finds.
"""
from __future__ import annotations

import argparse
import collections
import os
import time
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import least_squares

from core.calib.compare import compare_models
from core.matches import FLAG_UNSTABLE, ImageMatches, MatchSet
from core.sim import make_camera
from core.sim.render import board_corners, direction, facing_pose, render_board
from core.targets import detect_image, detect_images, parse_target
from core.targets.detect import wait_for_workers
from core.targets.chessboard import canonical_grid

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
if not DATA.is_dir():
    DATA = Path("/work/shared/data")
REAL = {  # folder: (inner corners, OpenCV model)
    "ccalib_omnidir_catadioptric": ((9, 6), "fisheye"),
    "ocamcalib_fisheye190": ((7, 6), "fisheye"),
    "ocamcalib_kaidan_catadioptric": ((11, 7), "fisheye"),
    "ocamcalib_ladybug_wide": ((8, 5), "pinhole"),
    "ocamcalib_mei_catadioptric": ((8, 6), "fisheye"),
    "ros_fisheye_mono_8x6": ((8, 6), "fisheye"),
    "urban_fisheye1": ((8, 6), "fisheye"),
    "urban_fisheye2": ((8, 6), "fisheye"),
}
BOARD = "chessboard:9x6:0.25"
CAMERAS = {  # name: (camera, polar angle range of the board centre (deg), distance range)
    "pinhole": (make_camera("pinhole", (640, 480), seed=1), (0, 20), (4.0, 7.0)),
    "fisheye 200°": (make_camera("fisheye", (640, 480), seed=1, fov_deg=200), (0, 98),
                     (2.0, 4.5)),
    "catadioptric (parabolic)": (make_camera("parabolic", (640, 480), seed=1), (40, 108),
                                 (2.0, 4.5)),
}
CONDITIONS = {"clean": (0.0, 0.0), "blur σ 1.5 px": (1.5, 0.0), "noise σ 4": (0.0, 4.0),
              "blur 1 + noise 3": (1.0, 3.0)}   # (blur sigma px, noise sigma grey levels)
FOLDS = 5
_TERM = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)


def plain_opencv(gray, size):
    """The tutorial loop: (C*R, 2) corners or None."""
    ok, c = cv2.findChessboardCorners(
        gray, size, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    return cv2.cornerSubPix(gray, c, (5, 5), (-1, -1), _TERM).reshape(-1, 2).astype(float)


def sb_loop(gray, size):
    """OpenCV at its most accurate: ``findChessboardCornersSB`` (EXHAUSTIVE | ACCURACY),
    the tutorial loop where it fails. (C*R, 2) corners or None."""
    ok, c = cv2.findChessboardCornersSB(gray, size,
                                        flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
    return c.reshape(-1, 2).astype(float) if ok else plain_opencv(gray, size)


def _labelled(gray, px, size):
    """OpenCV's corners in the target's labelling (as Raycal's), (C*R, 2)."""
    return canonical_grid(gray, px.reshape(size[1], size[0], 2)).reshape(-1, 2)


# --- real sets: speed ---------------------------------------------------------------------
def _paths(folder):
    return sorted((DATA / folder / "images").iterdir())


def _cpu_s() -> float:
    """CPU seconds of this process and of Raycal's worker processes (Linux: /proc; NaN
    elsewhere). On a shared machine they measure the work where wall time measures the load."""
    from core.targets import detect as det
    total = time.process_time()
    ex = det._POOL.get("ex")
    for pid in getattr(ex, "_processes", None) or {}:
        try:
            f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            return float("nan")
        total += (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    return total


def _timed(fn):
    """(fn(), wall s, CPU s)."""
    t0, c0 = time.perf_counter(), _cpu_s()
    out = fn()
    return out, time.perf_counter() - t0, _cpu_s() - c0


def opencv_loop(paths, size, find):
    """(boards found, wall s, CPU s) of the plain one-process loop: ``cv2.imread`` and
    ``find`` per image, OpenCV's default threads."""
    return _timed(lambda: sum(find(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), size) is not None
                              for p in paths))


def sb_only(gray, size):
    """``findChessboardCornersSB`` (EXHAUSTIVE | ACCURACY) alone: (C*R, 2) or None."""
    ok, c = cv2.findChessboardCornersSB(gray, size,
                                        flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
    return c.reshape(-1, 2) if ok else None


def raycal_run(paths, size, workers):
    """(boards found, wall s, CPU s) of ``detect_images`` with ``workers`` processes: wall
    time until it returns (what a user waits for); CPU time also of the strategies its
    workers ran ahead in vain and finish after it returns (waited for before the next run)."""
    target = parse_target(f"chessboard:{size[0]}x{size[1]}:1")
    t0, c0 = time.perf_counter(), _cpu_s()
    found = sum(im.detection == "ok" for im in detect_images(
        paths, target, workers=workers).images.values())
    wall = time.perf_counter() - t0
    wait_for_workers()
    return found, wall, _cpu_s() - c0


def start_pool(workers) -> float:
    """Seconds to start Raycal's worker processes and run a first task in each (kept
    between runs; the GUI starts them ahead of a run, ``raycal detect`` at its start)."""
    if workers < 2:
        return 0.0
    t0 = time.perf_counter()
    detect_images([np.zeros((60, 80), np.uint8)] * workers, parse_target(BOARD),
                  workers=workers)
    return time.perf_counter() - t0


def speed_row(folder, workers, repeats):
    """One set: (images, reference name, {run: (found, best wall s, best CPU s)}) over
    ``repeats`` interleaved runs. The reference loop is the one of :func:`plain_opencv`
    (classic + cornerSubPix) and :func:`sb_only` that finds more boards; on a tie, the
    faster one."""
    size, _ = REAL[folder]
    paths = _paths(folder)
    runs = collections.defaultdict(list)
    for _ in range(repeats):
        runs["classic"].append(opencv_loop(paths, size, plain_opencv))
        runs["SB"].append(opencv_loop(paths, size, sb_only))
        for w in sorted({1, workers}):
            runs[w].append(raycal_run(paths, size, w))
    best = {k: (v[0][0], min(r[1] for r in v), min(r[2] for r in v)) for k, v in runs.items()}
    ref = max(("classic", "SB"), key=lambda k: (best[k][0], -best[k][1]))
    return len(paths), ref, best


def speed_table(sets, workers, repeats=1):
    ws = sorted({1, workers})
    print(f"### Speed on the real sets: images per second (decoding included), best of "
          f"{repeats}; reference = the plain one-process OpenCV loop (classic + cornerSubPix, "
          "or findChessboardCornersSB, whichever finds more boards, the faster on a tie; "
          "default OpenCV threads); ratio = Raycal's img/s / the reference's. wall ms/img: "
          "Raycal's time per image (with 1 worker: in-process detect_images, the figure to "
          "compare between versions of the detector); CPU ms/img: "
          "all processes' CPU time per image (Raycal's: strategies run ahead in vain "
          "included); 'CPU-bound ratio' = min(workers, cores) × "
          "reference CPU / Raycal CPU: the ratio on free cores if the loop's wall time is its "
          "CPU time, the figure a loaded shared machine's wall clock cannot show\n")
    print(f"Raycal's worker processes started in {start_pool(workers):.2f} s (once; kept "
          "between runs; not in the figures, nor is the loop's process start or import)\n")
    print("| set | images | reference: found | img/s | CPU ms/img | " + " | ".join(
        f"Raycal {w}: found | img/s | ratio | wall ms/img | CPU ms/img" for w in ws)
        + f" | CPU-bound ratio, {workers} workers |")
    print("|---|---|---|---|---|" + "---|---|---|---|---|" * len(ws) + "---|")
    tot = collections.defaultdict(float)
    for folder in sets:
        n, ref, best = speed_row(folder, workers, repeats)
        for key, k in [("ref", ref)] + [(w, w) for w in ws]:
            for j, part in enumerate(("found", "wall", "cpu")):
                tot[(key, part)] += best[k][j]
        tot["n"] += n
        _speed_line(folder, n, f"{ref} ", {"ref": best[ref]} | {w: best[w] for w in ws},
                    ws, workers)
    _speed_line("**all**", int(tot["n"]), "", {k: tuple(tot[(k, p)] for p in (
        "found", "wall", "cpu")) for k in ["ref"] + ws}, ws, workers)
    print()


def _speed_line(name, n, ref_name, figs, ws, workers):
    """One table row from figs {"ref"|workers: (found, wall s, CPU s)}."""
    ref = figs["ref"]
    cells = [f"{ref_name}{int(ref[0])}", f"{n / ref[1]:.1f}", f"{1e3 * ref[2] / n:.0f}"]
    for w in ws:
        f = figs[w]
        cells += [f"{int(f[0])}", f"{n / f[1]:.1f}", f"{ref[1] / f[1]:.2f}",
                  f"{1e3 * f[1] / n:.1f}", f"{1e3 * f[2] / n:.1f}"]
    cores = min(workers, os.cpu_count() or 1)
    cells.append(f"{cores * ref[2] / figs[workers][2]:.2f}")
    print(f"| {name} | {n} | " + " | ".join(cells) + " |", flush=True)


# --- real sets: accuracy ------------------------------------------------------------------
_FISH_FLAGS = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW


def opencv_fit(objs, imgs, wh, model, guess=None):
    """(in-sample RMS px, (K, D)) of OpenCV's ``model`` ("fisheye"/"pinhole"), or (NaN, None).

    The fisheye fit is run from OpenCV's own initialisation, from an equidistant guess
    (focal = image height / π, centre of the image) and from ``guess`` (K, D) if given
    (the full-data fit, for a cross-validation fold); the lowest RMS is kept: one start
    alone sometimes ends in a poor local minimum, or OpenCV's extrinsic re-initialisation
    throws, on a fold."""
    if model == "pinhole":
        rms, K, d, _, _ = cv2.calibrateCamera([o.astype(np.float32) for o in objs],
                                              [i.astype(np.float32) for i in imgs], wh, None, None)
        return rms, (K, d)
    w, h = wh
    K0 = np.array([[h / np.pi, 0, (w - 1) / 2], [0, h / np.pi, (h - 1) / 2], [0, 0, 1]])
    best = (float("nan"), None)
    starts = [(np.eye(3), np.zeros(4), 0), (K0, np.zeros(4), cv2.fisheye.CALIB_USE_INTRINSIC_GUESS)]
    if guess is not None:
        starts.append((guess[0], np.ravel(guess[1]), cv2.fisheye.CALIB_USE_INTRINSIC_GUESS))
    for K, d0, extra in starts:
        try:
            rms, K, d, _, _ = cv2.fisheye.calibrate(
                [o[:, None] for o in objs], [i[:, None] for i in imgs], wh, K.copy(),
                d0.copy(), flags=_FISH_FLAGS | extra)
        except cv2.error:
            continue
        if best[1] is None or rms < best[0]:
            best = (rms, (K, d))
    return best


def opencv_test_residuals(model, intrinsics, X, px):
    """(N, 2) px residuals of one held-out image, its pose fitted with intrinsics frozen."""
    K, d = intrinsics
    if model == "pinhole":
        _, rv, tv = cv2.solvePnP(X, px, K, d)
        return cv2.projectPoints(X, rv, tv, K, d)[0].reshape(-1, 2) - px
    un = cv2.fisheye.undistortPoints(px.reshape(-1, 1, 2), K, d).reshape(-1, 2)
    _, rv, tv = cv2.solvePnP(X, un, np.eye(3), None)

    def res(x):
        return (cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), x[:3], x[3:], K, d)[0]
                .reshape(-1, 2) - px).ravel()
    return res(least_squares(res, np.r_[rv.ravel(), tv.ravel()], method="lm").x).reshape(-1, 2)


def opencv_rms_cv(objs, imgs, wh, model):
    """(in-sample RMS, 5-fold CV RMS) px of OpenCV's ``model``; CV folds = image index mod 5."""
    rms, full = opencv_fit(objs, imgs, wh, model)
    errs = []
    for f in range(FOLDS):
        train = [k for k in range(len(objs)) if k % FOLDS != f]
        _, fit = opencv_fit([objs[k] for k in train], [imgs[k] for k in train], wh, model,
                            full)
        if fit is None or np.isnan(rms):
            return rms, float("nan")
        try:   # a degenerate fold fit (OpenCV's fisheye on a mirror) cannot pose an image
            errs += [opencv_test_residuals(model, fit, objs[k], imgs[k])
                     for k in range(len(objs)) if k % FOLDS == f]
        except cv2.error:
            return rms, float("nan")
    e = np.concatenate(errs)
    return rms, float(np.sqrt(np.mean(np.sum(e ** 2, axis=1))))


def _corner_sets(folder):
    """({image: Raycal's ImageMatches}, {image: SB-loop corners}, X (N, 3), image size)."""
    size, _ = REAL[folder]
    target = parse_target(f"chessboard:{size[0]}x{size[1]}:1")
    ms = detect_images(_paths(folder), target)
    rc = {k: im for k, im in ms.images.items() if im.detection == "ok"}
    sb = {}
    for p in _paths(folder):
        g = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        c = sb_loop(g, size)
        if c is not None:
            sb[p.name] = _labelled(g, c, size)
    return rc, sb, target.points, ms.image_size


def _raycal_rows(corners, X, wh, models):
    """Raycal's recommended model and {model: (RMS, CV RMS)}; corners: {image: (N, 2)
    px} (no uncertainty) or {image: ImageMatches} (Raycal's, fitted with its weights)."""
    ms = MatchSet(target="chessboard", image_size=tuple(wh))
    for k, c in corners.items():
        ms.add_image(c.copy() if isinstance(c, ImageMatches)
                     else ImageMatches.new(k, c, np.arange(len(X)), X))
    cmp = compare_models(ms, models)
    return cmp.recommended, {r["model"]: (r["rms_px"], r["cv_rms_px"]) for r in cmp.rows}


DIVERGED_PX = 10.0   # an in-sample RMS above this: the model does not fit (corners err < 1 px)


def _fit_cell(rms, cv_rms):
    if np.isnan(rms):
        return "failed"
    if rms > DIVERGED_PX:
        return f"diverged ({rms:.0f})"
    return f"{rms:.3f} / {cv_rms:.3f}"


def accuracy_table(sets, raycal_models):
    print("### Accuracy on the real sets: the same model fitted on each corner set "
          "(images both detectors find; in brackets Raycal's corners flagged unstable), "
          f"RMS / 5-fold CV RMS px ('diverged': in-sample RMS > {DIVERGED_PX:g} px, "
          "'failed': OpenCV threw). OpenCV's fits use every corner; Raycal's model on "
          "Raycal's corners uses their weights (unstable ones left out of the fit, still "
          "scored in CV)\n")
    print("| set | images | OpenCV model | on SB's corners | on Raycal's | Raycal's model "
          "| on SB's corners | on Raycal's |")
    print("|---|---|---|---|---|---|---|---|")
    for folder in sets:
        size, model = REAL[folder]
        rc, sb, X, wh = _corner_sets(folder)
        common = [k for k in rc if k in sb]
        cols = []
        n_unstable = sum(int(((rc[k].point_flags & FLAG_UNSTABLE) != 0).sum()) for k in common)
        for corners in (sb, {k: im.pixels for k, im in rc.items()}):
            cols.append(opencv_rms_cv([X] * len(common), [corners[k] for k in common], wh, model))
        line = f"| {folder} | {len(common)} ({n_unstable}) | {model} | " + " | ".join(
            _fit_cell(a, b) for a, b in cols)
        if raycal_models:
            models = raycal_models if model != "pinhole" else ("pinhole", "fisheye")
            rec, rows_rc = _raycal_rows({k: rc[k] for k in common}, X, wh, models)
            _, rows_sb = _raycal_rows({k: sb[k] for k in common}, X, wh, (rec,))
            line += f" | {rec} | " + " | ".join(
                f"{r[rec][0]:.3f} / {r[rec][1]:.3f}" for r in (rows_sb, rows_rc))
        print(line + " |", flush=True)
    print()


# --- simulator renders ----------------------------------------------------------------------
def rendered_views(cam, angles, dists, board, n, seed, blur=0.0, noise=0.0):
    """n renders (image, true corners (N, 2) px) with the board fully inside the image."""
    rng = np.random.default_rng(seed)
    w, h = cam.image_size
    out = []
    while len(out) < n:
        R, t = facing_pose(board, direction(rng.uniform(*angles), rng.uniform(0, 360)),
                           rng.uniform(*dists), rng.uniform(-35, 35, 3))
        tc = board_corners(cam, R, t, board)
        if (np.isnan(tc).any() or tc.min() < 6 or tc[:, 0].max() > w - 7
                or tc[:, 1].max() > h - 7):
            continue
        img = render_board(cam, R, t, board, blur_sigma=blur, noise_sigma=noise,
                           seed=int(rng.integers(1 << 30)))[0]
        out.append((img, tc))
    return out


def _detectors(board):
    size = board.pattern_size

    def raycal(g):
        im = detect_image(g, board)
        return (im.pixels, (im.point_flags & FLAG_UNSTABLE) != 0) if im.detection == "ok" else None
    return {"tutorial loop": lambda g: _opt(plain_opencv(g, size), g, size),
            "SB loop": lambda g: _opt(sb_loop(g, size), g, size),
            "Raycal": raycal}


def _opt(px, gray, size):
    return None if px is None else _labelled(gray, px, size)


def _rms(es):
    return float(np.sqrt(np.mean(np.concatenate(es) ** 2)))


def _cell(errs, n):
    found = [e for e in errs if e is not None]
    e = np.concatenate(found) if found else np.array([np.nan])
    return f"{len(found)}/{n}: {np.sqrt(np.mean(e ** 2)):.3f} / {np.percentile(e, 99):.3f}"


def rendered_table(n_views):
    board = parse_target(BOARD)
    print(f"### Simulator renders, board fully visible ({n_views} per camera and condition, "
          "one thread): boards found, corner error RMS / p99 px\n")
    dets = _detectors(board)
    print("| camera | condition | " + " | ".join(dets) + " | Raycal, stable corners (unstable) "
          "| Raycal RMS / SB RMS (SB's views): all, stable |")
    print("|---|---|" + "---|" * (len(dets) + 2))
    for cname, (cam, angles, dists) in CAMERAS.items():
        for cond, (blur, noise) in CONDITIONS.items():
            views = rendered_views(cam, angles, dists, board, n_views, 21, blur, noise)
            errs = {k: [] for k in dets}
            stable = []
            for img, tc in views:
                for k, fn in dets.items():
                    px = fn(img)
                    if k == "Raycal":
                        stable.append(None if px is None else ~px[1])
                        px = None if px is None else px[0]
                    errs[k].append(None if px is None else np.linalg.norm(px - tc, axis=1))
            errs["stable"] = [None if e is None else e[m] for e, m in zip(errs["Raycal"], stable)]
            cells = [_cell(errs[k], len(views)) for k in (*dets, "stable")]
            cells[-1] += f" ({sum(int((~m).sum()) for m in stable if m is not None)})"
            ratios = []
            for k in ("Raycal", "stable"):
                both = [(a, b[m]) for a, b, m in zip(errs[k], errs["SB loop"], stable)
                        if a is not None and b is not None]
                ratios.append(f"{_rms([a for a, _ in both]) / _rms([b for _, b in both]):.2f}"
                              if both else "nan")
            print(f"| {cname} | {cond} | " + " | ".join(cells) + f" | {', '.join(ratios)} |",
                  flush=True)
    print()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", type=int, default=6, help="renders per camera and condition")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--repeats", type=int, default=1, help="speed: best of this many runs")
    ap.add_argument("--sets", default=",".join(REAL), help="real sets (comma-separated)")
    ap.add_argument("--raycal-models", default="fisheye,unified",
                    help="models Raycal recommends from ('' to skip; pinhole,fisheye for the "
                         "narrow lens)")
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--skip-accuracy", action="store_true")
    ap.add_argument("--skip-rendered", action="store_true")
    a = ap.parse_args()
    sets = [s for s in a.sets.split(",") if s]
    print(f"OpenCV {cv2.__version__}, {os.cpu_count()} cores\n")
    if DATA.is_dir() and not a.skip_speed:
        speed_table(sets, a.workers, a.repeats)
    if DATA.is_dir() and not a.skip_accuracy:
        accuracy_table(sets, tuple(m for m in a.raycal_models.split(",") if m))
    if not a.skip_rendered:
        rendered_table(a.views)


if __name__ == "__main__":
    main()
