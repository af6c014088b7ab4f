"""Finding a target in images: one image, or many in parallel over all cores.

Synopsis::

    from core.targets import parse_target, detect_image, detect_images, DetectOptions
    board = parse_target("chessboard:9x6:25mm")
    im = detect_image("img0.png", board)            # ImageMatches, im.detection == "ok" …
    ms = detect_images(paths, board, progress=cb, cancel=event)   # MatchSet, all cores
    start_workers()                                   # ahead of a run: workers start now

OpenCV does the work. A chessboard is tried, in order, with

1. the classic ``findChessboardCorners`` (adaptive threshold) — fast, and it copes
   well with the curved squares of fisheye and mirror images;
2. ``findChessboardCornersSB`` (``CALIB_CB_EXHAUSTIVE | CALIB_CB_ACCURACY |
   CALIB_CB_NORMALIZE_IMAGE``) — 10-50× slower, finds boards the classic one misses
   (low contrast, blur, strong perspective);
3. the classic detector on a 2× upscaled image (small boards; images up to
   :data:`UPSCALE_MAX` px);
4. locally rectified views (:mod:`core.targets.rectify`): perspective views of an
   approximate equidistant fisheye, and an unwrapped panorama of a catadioptric ring;
   corners found there are mapped back to the original image.

Images of at least :data:`HALF_RES_MIN` px are searched by the classic finder at half
resolution first, on every other pixel (its corners then get ``cornerSubPix`` at full
resolution); where
that grid's refinement leaves unstable corners, the search is repeated at full
resolution and the grid with fewer unstable corners kept.

Whichever finds the board, its corners are then refined in the original image in
locally rectified patches by a point-symmetry fit (:mod:`core.targets.refine`), each
with a standard error ``sigma_px``; corners whose refinement is unstable are flagged
:data:`core.matches.FLAG_UNSTABLE` (weight 0 in :func:`core.matches.observation_weights`).
On every real chessboard set the same model's RMS and cross-validated RMS are lower on
these corners than on OpenCV's ``findChessboardCornersSB`` corners, and on renders
their error is 0.06-0.3 × SB's (``benchmarks/detection.py``); the refinement costs
about 0.9-1.6 ms of CPU per image of 48-77 corners (``cornerSubPix``, which it
replaced, 0.1-0.3 ms).

ChArUco boards use ``cv2.aruco.CharucoDetector`` (partial views allowed, status
``partial``), circle grids ``findCirclesGrid``. The first strategy that succeeds
is kept; ``quality["method"]`` names it.

Every image gets ``detection`` ∈ :data:`STATUSES` and a one-line ``reason``:
``ok``, ``partial`` (some ChArUco corners), ``no target``, ``unreadable`` (missing,
empty, truncated or undecodable file), ``too small`` (cannot hold the target),
``error`` (an unexpected failure — the run goes on). Images without a usable
detection are ``REJECTED`` and have no points.

Quality (``ImageMatches.quality``, plain floats): ``n_points``; ``coverage`` (area of
the points' convex hull / image area); ``refine_rms_px`` and
``refine_max_px`` (how far the refinement moved the detected points); ``n_unstable``;
``width``, ``height``, ``time_s``, ``method``. (A chessboard's edge width, OpenCV's
sharpness figure, is not measured here: :func:`core.targets.chessboard.edge_width`, on
request.) ChArUco corners are ``cornerSubPix``'s,
except where it moved a point more than ``options.max_refine_shift``: that point keeps
the detector's position and ``point_flags`` has :data:`core.matches.FLAG_REFINE_MOVED`.

Corner order: ids follow the target (:mod:`core.targets.targets`). Of the labelings
OpenCV may return for a grid (flips, and transposes for square grids), the one is
kept whose black squares are the even ones and whose handedness matches the optics
(``options.mirrored`` for a mirror that flips the image), so every image of a camera
is labelled alike.
"""
from __future__ import annotations

import collections
import concurrent.futures as cf
import multiprocessing as mp
import os
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from core.errors import RaycalError
from core.jobs import Cancelled, Reporter, is_cancelled
from core.matches import (AUTO, FLAG_REFINE_MOVED, FLAG_UNSTABLE, REJECTED, ImageMatches,
                          MatchSet)
from core.pool import default_workers, init_worker
from core.threads import blas_threads
from core.targets.chessboard import (SB_FLAGS, SUBPIX_CRITERIA, canonical_grid, find_chessboard,
                                     subpix)
from core.targets.imageio import load_gray
from core.targets.rectify import find_chessboard_rectified
from core.targets.refine import refine_grid
from core.targets.targets import Charuco, Chessboard, CircleGrid, Target, TargetError

STATUSES = ("ok", "partial", "no target", "unreadable", "too small", "error")
USABLE = ("ok", "partial")


@dataclass(frozen=True)
class DetectOptions:
    """Detector settings (all have sensible defaults).

    fallbacks: try ``findChessboardCornersSB``, upscaling and rectified views when
        the classic detector fails (chessboards; ChArUco and circles: upscaling and
        clustering);
    rectify: allow the rectified-view fallback (the slowest step);
    mirrored: the optics mirror the image (a catadioptric camera with one mirror):
        the board then appears with flipped handedness;
    max_refine_shift: px; a ChArUco corner that ``cornerSubPix`` moves farther is
        flagged and keeps the detector's position (chessboards: see ``refine``);
    min_charuco_corners: fewer ChArUco corners than this is "no target";
    sb_flags: flags for ``findChessboardCornersSB`` (None: EXHAUSTIVE|ACCURACY|NORMALIZE).
    """

    fallbacks: bool = True
    rectify: bool = True
    mirrored: bool = False
    max_refine_shift: float = 1.0
    min_charuco_corners: int = 6
    sb_flags: int | None = None


# --- one image ---------------------------------------------------------------------------
def detect_image(source, target: Target, options: DetectOptions | None = None,
                 image_id: str | None = None) -> ImageMatches:
    """Detect ``target`` in one image (a path or an (H, W[, C]) array).

    Returns ImageMatches with pixels (N, 2) px, point_ids (N,), points (N, 3) in
    target units, ``detection``/``reason``, ``quality`` and ``point_flags``.
    Never raises for a bad image: the failure is its status.
    """
    opts = options or DetectOptions()
    iid, path = _ident(source, image_id)
    r = _detect_staged(source, target, opts, iid, _first_stage(target))
    spent, gray = r.seconds, r.gray
    if r.image is None:
        for stage in stages_for(target, opts, gray.shape)[1:]:
            r = _detect_staged(source, target, opts, iid, stage, gray)
            spent += r.seconds
            if r.image is not None:
                break
    if r.image is None:
        return _no_target(iid, path, target, gray.shape, spent)
    if "time_s" in r.image.quality:
        r.image.quality["time_s"] = spent
    return r.image


#: a chessboard's search strategies in order (module docstring), each one task in a pool:
#: "classic" (at half resolution on images of at least HALF_RES_MIN px), "full" (the classic
#: finder at full resolution on those), then the fallbacks
CHESSBOARD_STAGES = ("classic", "full", "sb", "upscaled", "rectified")


def _first_stage(target: Target) -> str:
    return "classic" if isinstance(target, Chessboard) else "whole"


def stages_for(target: Target, opts: DetectOptions, shape) -> tuple[str, ...]:
    """The strategies that apply to an image of ``shape`` (H, W), in order
    (:data:`CHESSBOARD_STAGES`; other targets: ("whole",), one search)."""
    if not isinstance(target, Chessboard):
        return ("whole",)
    side = max(shape)
    apply = {"classic": True, "full": side >= HALF_RES_MIN, "sb": opts.fallbacks,
             "upscaled": opts.fallbacks and side <= UPSCALE_MAX,
             "rectified": opts.fallbacks and opts.rectify}
    return tuple(s for s in CHESSBOARD_STAGES if apply[s])


@dataclass(frozen=True)
class StageResult:
    """What one stage of an image's search gives (:func:`_detect_staged`).

    image: the image's answer — the target found, or "unreadable", "too small",
        "error" — or None: this stage did not find the target (the later ones decide);
    seconds: wall time spent (decoding included);
    gray: (H, W) uint8, the image decoded here when ``image`` is None (handed to the
        later stages), else None.
    """

    image: ImageMatches | None
    seconds: float
    gray: np.ndarray | None = None


def _ident(source, image_id) -> tuple[str, str | None]:
    """(image id, path or None for an array)."""
    path = None if isinstance(source, np.ndarray) else str(source)
    return (image_id if image_id is not None else (Path(path).name if path else "image")), path


def _detect_staged(source, target: Target, opts: DetectOptions, image_id, stage: str,
                   gray=None) -> StageResult:
    """One strategy of :func:`detect_image`'s search (``stage``: one of
    :func:`stages_for`). ``gray``: the image already decoded (by an earlier stage), else
    ``source`` is decoded."""
    iid, path = _ident(source, image_id)
    t0 = time.perf_counter()
    decoded = gray is None
    try:
        if decoded:
            gray, why = load_gray(source)
            if gray is None:
                return StageResult(_failed(iid, path, "unreadable", why), time.perf_counter() - t0)
        h, w = gray.shape
        quality = {"width": float(w), "height": float(h)}
        small = _too_small(gray.shape, target)
        if small:
            return StageResult(_failed(iid, path, "too small", small, quality),
                               time.perf_counter() - t0)
        found = _detect(gray, target, opts, stage)
        quality["time_s"] = time.perf_counter() - t0
        if found is None:
            return StageResult(None, quality["time_s"], gray if decoded else None)
        ids, px, method = found
        base = dict(quality)
        im = _result(iid, path, gray, target, ids, px, method, opts, quality)
        if stage == "classic" and im.quality["n_unstable"] and max(h, w) >= HALF_RES_MIN:
            # unstable corners after the half-resolution shortcut: search at full resolution
            again = _detect_chessboard(gray, target, opts, half_res=False)
            if again is not None:
                im2 = _result(iid, path, gray, target, *again, opts, base)
                if im2.quality["n_unstable"] < im.quality["n_unstable"]:
                    im = im2
        return StageResult(im, quality["time_s"])
    except (cv2.error, RaycalError, MemoryError, np.linalg.LinAlgError) as e:
        msg = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
        return StageResult(_failed(iid, path, "error", f"detector failed: {msg}"),
                           time.perf_counter() - t0)


def _no_target(iid, path, target, shape, seconds) -> ImageMatches:
    """The answer for an image of ``shape`` (H, W) where every strategy failed."""
    h, w = shape
    return _failed(iid, path, "no target", _not_found(target),
                   {"width": float(w), "height": float(h), "time_s": seconds})


def _failed(iid, path, status, reason, quality=None) -> ImageMatches:
    return ImageMatches.new(iid, np.zeros((0, 2)), np.zeros(0), np.zeros((0, 3)),
                            status=REJECTED, detection=status, reason=reason, path=path,
                            quality=dict(quality or {}))


def _not_found(target: Target) -> str:
    if isinstance(target, Chessboard):
        return f"no {target.cols}x{target.rows} chessboard found"
    if isinstance(target, Charuco):
        return (f"no {target.squares_x}x{target.squares_y} ChArUco board found "
                f"({target.dictionary})")
    if isinstance(target, CircleGrid):
        kind = "asymmetric circle grid" if target.asymmetric else "circle grid"
        return f"no {target.cols}x{target.rows} {kind} found"
    return "no target found"


def _too_small(shape, target: Target) -> str:
    h, w = shape
    if isinstance(target, (Chessboard, CircleGrid)):
        n_small, n_big = sorted((target.cols + 1, target.rows + 1))
    elif isinstance(target, Charuco):
        n_small, n_big = sorted((target.squares_x, target.squares_y))
    else:
        return ""
    px = 4  # a square (or cell) needs a few pixels to be found at all
    lo, hi = sorted((w, h))
    if lo < px * n_small or hi < px * n_big:
        return f"image is {w}x{h} px, too small for a {target.spec} target"
    return ""


def _detect(gray, target, opts, stage):
    """(ids (N,), pixels (N, 2), method) or None; ``stage``: see :func:`stages_for`."""
    if isinstance(target, Chessboard):
        return _detect_chessboard(gray, target, opts, stages=(stage,))
    if isinstance(target, Charuco):
        return _detect_charuco(gray, target, opts)
    if isinstance(target, CircleGrid):
        return _detect_circles(gray, target, opts)
    raise TargetError(f"target {target.spec} has no image detector; import its "
                     f"correspondences instead (raycal import-matches)")


# --- chessboard -----------------------------------------------------------------------------
UPSCALE_MAX = 1280  # px: larger images are not upscaled (cost grows with the area)
HALF_RES_MIN = 1000  # px: larger images are searched at half resolution first (up to 4× faster)
# cornerSubPix of the half-resolution finder's corners only has to bring them into the basin
# of the patch refinement, which moves them on: 10 iterations to 0.01 px instead of 40 to
# 0.001 cost 20-30 % less and moved the refined corners of the real sets by 0.003 px RMS
START_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 10, 0.01)


def _detect_chessboard(gray, target: Chessboard, opts, half_res: bool = True,
                       stages=CHESSBOARD_STAGES):
    """The chessboard strategies of :data:`CHESSBOARD_STAGES` in order (module
    docstring), those in ``stages`` only (the fallbacks only with ``opts.fallbacks``;
    without ``half_res`` "classic" is the full-resolution search)."""
    size = target.pattern_size
    flags = SB_FLAGS if opts.sb_flags is None else opts.sb_flags
    px, method = None, ""
    h, w = gray.shape
    # the half-resolution finder's corners can be several px off near a fisheye's rim:
    # cornerSubPix at full resolution brings them into the basin of the patch refinement
    # (core.targets.refine). (Full-resolution corners are refined as found: a cornerSubPix
    # start there raised ros_fisheye_mono_8x6's RMS from 0.470 to 0.487 px.)
    # Every other pixel, not an area average: averaging greys the points where squares
    # of a colour touch, and the finder, which must cut them apart by thresholding and
    # dilation, then fails more often or only after more attempts (on the four real sets
    # of ≥ 1000 px, subsampling failed 2 of 52 images and cost 0.6-1.0× the averaged
    # image's search time, which failed 5)
    classic = "classic" in stages
    half = half_res and max(h, w) >= HALF_RES_MIN
    if classic and half:   # find at half resolution
        small = np.ascontiguousarray(gray[::2, ::2])
        q, _ = find_chessboard(small, size, sb=False, refine=False)
        if q is not None:
            px, method = subpix(gray, 2.0 * q, size, START_CRITERIA), "classic"
    if px is None:
        full = "full" in stages if half else classic
        px, method = find_chessboard(gray, size, flags, classic=full,
                                     sb="sb" in stages and opts.fallbacks, refine=False)
    if px is None and opts.fallbacks:
        if "upscaled" in stages and max(h, w) <= UPSCALE_MAX:
            big = cv2.resize(gray, (2 * w, 2 * h), interpolation=cv2.INTER_CUBIC)
            px, m = find_chessboard(big, size, sb=False)
            if px is not None:
                px, method = (px + 0.5) / 2.0 - 0.5, f"upscaled-{m}"
        if px is None and "rectified" in stages and opts.rectify:
            px, method = find_chessboard_rectified(gray, size)
    if px is None:
        return None
    grid = canonical_grid(gray, px.reshape(size[1], size[0], 2), opts.mirrored, colours=True)
    return target.ids.copy(), grid.reshape(-1, 2), method


# --- ChArUco ------------------------------------------------------------------------------
_BOARDS: dict[str, object] = {}


def _charuco_detector(target: Charuco):
    det = _BOARDS.get(target.spec)
    if det is None:
        cp = cv2.aruco.CharucoParameters()
        cp.tryRefineMarkers = True
        dp = cv2.aruco.DetectorParameters()
        dp.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        det = cv2.aruco.CharucoDetector(target.board(), cp, dp)
        _BOARDS[target.spec] = det
    return det


def _detect_charuco(gray, target: Charuco, opts):
    det = _charuco_detector(target)
    tries = [(gray, 1.0)]
    h, w = gray.shape
    if opts.fallbacks and max(h, w) <= UPSCALE_MAX:
        tries.append((None, 2.0))
    for img, scale in tries:
        if img is None:
            img = cv2.resize(gray, (int(w * scale), int(h * scale)), interpolation=cv2.INTER_CUBIC)
        corners, ids, _, _ = det.detectBoard(img)
        if ids is not None and len(ids) >= opts.min_charuco_corners:
            px = corners.reshape(-1, 2).astype(float)
            if scale != 1.0:
                px = (px + 0.5) / scale - 0.5
            ids = ids.reshape(-1).astype(np.int64)
            order = np.argsort(ids)
            return ids[order], px[order], "charuco" if scale == 1.0 else "upscaled-charuco"
    return None


# --- circle grids ------------------------------------------------------------------------------
def _blob_detector(gray, n_points: int):
    p = cv2.SimpleBlobDetector_Params()
    h, w = gray.shape
    p.minArea = 9.0
    p.maxArea = float(max(p.minArea + 1.0, 0.5 * h * w / max(n_points, 1)))
    p.filterByConvexity = False
    p.minInertiaRatio = 0.05
    return cv2.SimpleBlobDetector_create(p)


def _detect_circles(gray, target: CircleGrid, opts):
    size = target.pattern_size
    base = cv2.CALIB_CB_ASYMMETRIC_GRID if target.asymmetric else cv2.CALIB_CB_SYMMETRIC_GRID
    blobs = _blob_detector(gray, len(target))
    variants = [(gray, base), (255 - gray, base)]
    if opts.fallbacks:
        clustering = base | cv2.CALIB_CB_CLUSTERING
        variants += [(gray, clustering), (255 - gray, clustering)]
    for img, flags in variants:
        ok, c = cv2.findCirclesGrid(img, size, flags=flags, blobDetector=blobs)
        if ok:
            px = c.reshape(-1, 2).astype(float)
            if not target.asymmetric:
                px = canonical_grid(gray, px.reshape(size[1], size[0], 2), opts.mirrored,
                                    colours=False).reshape(-1, 2)
            return target.ids.copy(), px, "circles"
    return None


# --- result and quality -------------------------------------------------------------------------
def _result(iid, path, gray, target, ids, px, method, opts, quality) -> ImageMatches:
    h, w = gray.shape
    n = len(ids)
    px, flags, sigma = _refine(gray, target, ids, px, opts, quality)
    hull = cv2.convexHull(px.astype(np.float32).reshape(-1, 1, 2))
    quality["coverage"] = float(cv2.contourArea(hull) / (w * h))
    quality["n_points"] = float(n)
    quality["method"] = method
    status, reason = "ok", f"{n} points ({method})"
    if isinstance(target, Charuco) and n < len(target):
        status, reason = "partial", f"{n} of {len(target)} ChArUco corners ({method})"
    if flags.any():
        reason += f"; {int(np.count_nonzero(flags))} flagged"
    return ImageMatches.new(iid, px, ids, target.points_of(ids), status=AUTO,
                            detection=status, reason=reason, path=path, quality=quality,
                            point_flags=flags, sigma_px=sigma)


def _refine(gray, target, ids, px, opts, quality):
    """Sub-pixel corners: (pixels (N, 2), point_flags (N,), sigma_px (N,)).

    A chessboard's corners are refined in locally rectified patches
    (:func:`core.targets.refine.refine_grid`: an uncertainty per corner, unstable
    ones flagged :data:`FLAG_UNSTABLE`); ChArUco's by ``cornerSubPix`` in a window
    clear of the markers, a point moved more than ``opts.max_refine_shift`` keeping
    the detector's position (:data:`FLAG_REFINE_MOVED`); circle centres as found.
    Sets ``refine_rms_px``/``refine_max_px`` (how far the corners moved) and
    ``n_unstable`` in ``quality``."""
    n = len(ids)
    flags = np.zeros(n, np.uint8)
    sigma = np.full(n, np.nan)
    shift = np.full(n, np.nan)
    if isinstance(target, Chessboard):
        ref = refine_grid(gray, px.reshape(target.rows, target.cols, 2))
        px, sigma, shift = ref.pixels, ref.sigma_px, ref.moved_px
        flags[ref.unstable] |= FLAG_UNSTABLE
    elif isinstance(target, Charuco) and n >= 2:
        win = _charuco_window(px, ids, target)
        ref = cv2.cornerSubPix(gray, px.astype(np.float32).reshape(-1, 1, 2), (win, win),
                               (-1, -1), SUBPIX_CRITERIA).reshape(-1, 2).astype(float)
        shift = np.linalg.norm(ref - px, axis=1)
        far = shift > opts.max_refine_shift
        flags[far] |= FLAG_REFINE_MOVED
        px = np.where(far[:, None], px, ref)   # a far move is not trusted: keep the detector's
    quality["refine_rms_px"] = float(np.sqrt(np.mean(shift ** 2))) if n else float("nan")
    quality["refine_max_px"] = float(np.max(shift)) if n else float("nan")
    quality["n_unstable"] = float(np.count_nonzero(flags & FLAG_UNSTABLE))
    return px, flags, sigma


def _charuco_window(px, ids, target: Charuco) -> int:
    """Half-window from the pixel distance between corners adjacent on the board."""
    cols = target.squares_x - 1
    pos = {int(i): k for k, i in enumerate(ids)}
    d = [np.linalg.norm(px[pos[i]] - px[pos[i + 1]]) for i in pos
         if (i + 1) in pos and (i % cols) != cols - 1]
    d += [np.linalg.norm(px[pos[i]] - px[pos[i + cols]]) for i in pos if (i + cols) in pos]
    s = float(np.min(d)) if d else 10.0
    clear = 0.5 * (target.square - target.marker) / target.square  # corner-to-marker gap
    return int(np.clip(s * min(clear, 1.0 / 3.0), 2, 11))


# --- many images ------------------------------------------------------------------------------
_POOL: dict = {}
_BUSY: set = set()   # tasks still running whose answers are no longer wanted (see _run_pool)


def _pool(n_workers: int) -> cf.ProcessPoolExecutor:
    """The process pool, kept between runs (starting workers costs ~1 s); "spawn"
    workers, so it is safe from a GUI or any threaded process."""
    ex = _POOL.get("ex")
    if ex is None or _POOL.get("n") != n_workers:
        _drop_pool()
        ex = cf.ProcessPoolExecutor(n_workers, mp_context=mp.get_context("spawn"),
                                    initializer=init_worker, initargs=(os.getpid(),))
        _POOL.update(ex=ex, n=n_workers)
    return ex


def _ready() -> None:
    """A worker's first task: importing this module (the detectors) is its work."""


def start_workers(workers: int | None = None) -> None:
    """Start :func:`detect_images`' worker processes now (``workers``, default all cores):
    they import in the background, so the next run with that many workers does not wait
    for them (~1 s). No-op when they are running or for one worker."""
    n = max(1, workers or os.cpu_count() or 1)
    if n > 1:
        ex = _pool(n)
        for _ in range(n):     # workers are spawned on demand: one trivial task each
            ex.submit(_ready)


def stop_workers() -> None:
    """End the worker processes now, killing any still at work (a process about to exit
    need not wait for a search whose answer is no longer wanted)."""
    _drop_pool(terminate=True)


def wait_for_workers(timeout: float | None = None) -> None:
    """Wait until the workers have finished the tasks left running by earlier runs."""
    cf.wait(list(_BUSY), timeout=timeout)


def _drop_pool(terminate: bool = False) -> None:
    ex = _POOL.pop("ex", None)
    _POOL.pop("n", None)
    _BUSY.clear()
    if ex is not None:
        if terminate:
            for p in list((getattr(ex, "_processes", None) or {}).values()):
                p.terminate()
        ex.shutdown(wait=terminate, cancel_futures=True)


def _task(args) -> StageResult:
    return _detect_staged(*args)


def image_ids_for(sources) -> list[str]:
    """Short unique ids for images: file names, or paths when names repeat."""
    names = [Path(s).name if not isinstance(s, np.ndarray) else f"image{k}"
             for k, s in enumerate(sources)]
    if len(set(names)) == len(names):
        return names
    return [str(s) if not isinstance(s, np.ndarray) else f"image{k}"
            for k, s in enumerate(sources)]


def detect_images(sources, target: Target, options: DetectOptions | None = None,
                  progress=None, cancel=None, workers: int | None = None,
                  image_ids=None) -> MatchSet:
    """Detect ``target`` in every image, in parallel (``workers`` processes, default all cores).

    sources: paths (or arrays); image_ids: their ids (default :func:`image_ids_for`).
    Progress ``(done, total, "name: status")`` per finished image; ``cancel`` stops
    the run (:class:`core.jobs.Cancelled`; images not started are dropped). The
    worker processes are kept for the next run; a chessboard's strategies run as
    separate tasks (:func:`_run_pool`), with the same results as one process. Returns
    a MatchSet in input order with ``target = target.spec`` and ``image_size`` = the
    most common size of the readable images.
    """
    sources = list(sources)
    opts = options or DetectOptions()
    ids = list(image_ids) if image_ids is not None else image_ids_for(sources)
    if len(ids) != len(sources) or len(set(ids)) != len(ids):
        raise RaycalError("image_ids must be unique, one per image")
    if not isinstance(target, (Chessboard, Charuco, CircleGrid)):
        raise TargetError(f"target {target.spec} has no image detector; import its "
                         f"correspondences instead (raycal import-matches)")
    rep = Reporter(progress, cancel, total=len(sources))
    rep.check()
    n_workers = max(1, min(workers or os.cpu_count() or 1, len(sources)))
    results: dict[int, ImageMatches] = {}
    if n_workers == 1:
        # small BLAS problems: threads only add overhead (core.threads keeps the
        # controller: threadpoolctl's search of the loaded libraries, 0.4-3 ms, done once)
        with blas_threads(0):
            for k, (s, iid) in enumerate(zip(sources, ids)):
                results[k] = detect_image(s, target, opts, iid)
                rep.step(f"{iid}: {results[k].detection}")
    else:
        _run_pool(sources, target, opts, ids, n_workers, results, rep, cancel)
    ms = MatchSet(target=target.spec)
    sizes: dict[tuple[int, int], int] = {}
    for k in range(len(sources)):
        im = results[k]
        ms.add_image(im)
        if "width" in im.quality:
            wh = (int(im.quality["width"]), int(im.quality["height"]))
            sizes[wh] = sizes.get(wh, 0) + 1
    if sizes:
        ms.image_size = max(sizes, key=sizes.get)
    return ms


def settle(stages: list) -> tuple[bool, ImageMatches | None, float]:
    """An image's answer from its stages' results (``stages[j]``: the
    :class:`StageResult` of stage j, or None while it is not back): (settled, answer,
    seconds of the stages up to the answer). The answer is that of the first stage that
    gives one, once every earlier stage has reported "not found" — what one process
    running the stages in order returns; (True, None, s): every stage failed."""
    spent = 0.0
    for r in stages:
        if r is None:
            return False, None, spent
        spent += r.seconds
        if r.image is not None:
            return True, r.image, spent
    return True, None, spent


def _run_pool(sources, target, opts, ids, n_workers, results, rep, cancel) -> None:
    """Detect in the pool's ``n_workers`` processes into ``results`` {index: ImageMatches}.

    A chessboard image's strategies (:func:`stages_for`) are separate tasks, the answer
    taken by :func:`settle`. Tasks that are needed — the next strategy of an
    image whose earlier ones all failed, then the classic finder of the next image —
    run first: a failing image's slow fallbacks (up to 100× the classic finder's time)
    start as soon as they are known to be needed and run beside the quick images instead
    of last. When no task is needed and a worker would be idle (the end of a run) on a
    core no other process wants (:func:`_free_core`), it runs the next strategy of an
    image a strategy failed on ahead, in case the running ones fail: the chain of a
    failing image shared by the cores. A task whose answer is no longer wanted is
    left to finish (an OpenCV call cannot be interrupted) and counted as busy by the next
    run. Only ``n_workers + 1`` tasks are handed to the pool at a time (one queued behind
    the running ones), so a needed task is never queued behind an early one."""
    ex = _pool(n_workers)
    plan = [[_first_stage(target)] for _ in sources]  # stages per image (all once it is read)
    got = [[None] for _ in sources]                   # StageResult per image and stage
    sent = [0] * len(sources)                         # stages handed to the pool per image
    gray: dict[int, np.ndarray] = {}                 # decoded images of failing ones
    fresh = collections.deque(range(len(sources)))   # images not started
    open_ = set()                                    # started, not settled
    running: dict = {}

    def finish(k, im):
        results[k] = im
        open_.discard(k)
        gray.pop(k, None)
        rep.step(f"{ids[k]}: {im.detection}")

    def fail(k, e):
        finish(k, _failed(ids[k], None if isinstance(sources[k], np.ndarray) else str(
            sources[k]), "error", f"detector failed: {type(e).__name__}: {e}"))

    def next_task(speculate):
        for k in sorted(open_):        # an image's next stage, needed: the earlier failed
            if sent[k] < len(plan[k]) and all(r is not None for r in got[k][:sent[k]]):
                return k
        if fresh:
            k = fresh.popleft()
            open_.add(k)
            return k
        if speculate:   # images a strategy has failed on and none found the board yet,
            # fewest strategies still running
            ahead = [k for k in open_ if sent[k] < len(plan[k]) and got[k][0] is not None
                     and all(r is None or r.image is None for r in got[k])]
            if ahead:
                return min(ahead, key=lambda k: (sum(r is None for r in got[k][:sent[k]]), k))
        return None

    try:
        while fresh or open_:
            while True:
                busy = len(running) + len(_BUSY)
                k = (next_task(speculate=busy < n_workers and _free_core(busy))
                     if busy <= n_workers else None)
                if k is None:
                    break
                j = sent[k]
                sent[k] += 1
                try:
                    running[ex.submit(_task, (sources[k], target, opts, ids[k], plan[k][j],
                                              gray.get(k)))] = k, j
                except (BrokenProcessPool, RuntimeError) as e:   # the pool died or is shut
                    fail(k, e)
                    _drop_pool()
            done, _ = cf.wait(running, timeout=0.2, return_when=cf.FIRST_COMPLETED)
            for f in done:
                k, j = running.pop(f)
                if k not in open_:       # settled meanwhile: a strategy run ahead in vain
                    continue
                try:
                    got[k][j] = r = f.result()
                except Exception as e:  # a crashed worker: that image only
                    fail(k, e)
                    if isinstance(e, BrokenProcessPool):
                        _drop_pool()
                    continue
                if r.gray is not None:            # the first stage failed: the others
                    gray[k] = r.gray
                    plan[k] = list(stages_for(target, opts, r.gray.shape))
                    got[k] += [None] * (len(plan[k]) - 1)
                ok, im, spent = settle(got[k])
                if ok:
                    if im is None:
                        im = _no_target(*_ident(sources[k], ids[k]), target,
                                        gray[k].shape, spent)
                    elif "time_s" in im.quality:   # the earlier stages' time too
                        im.quality["time_s"] = spent
                    finish(k, im)
            for f in [f for f, (k, _) in running.items() if k not in open_]:
                del running[f]           # answered: not waited for
                _abandon(f)
            if is_cancelled(cancel):
                raise Cancelled("cancelled")
    except BaseException:
        for f in running:
            _abandon(f)
        raise


def _free_core(busy: int) -> bool:
    """Whether the other processes leave a core free: the 1-minute load average less
    this pool's ``busy`` workers below the cores less one half (Unix; elsewhere True). On a
    loaded machine work run ahead in vain would take CPU from the others."""
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return True
    return load - busy < default_workers() - 0.5


def _abandon(f: cf.Future) -> None:
    """A task whose answer is no longer wanted: dropped if not started, else counted in
    :data:`_BUSY` until its worker is done with it."""
    if not f.cancel():
        _BUSY.add(f)
        f.add_done_callback(_BUSY.discard)


def summary(ms: MatchSet) -> dict[str, int]:
    """Number of images per detection status, in the order of :data:`STATUSES`."""
    counts = {s: 0 for s in STATUSES}
    for im in ms.images.values():
        counts[im.detection] = counts.get(im.detection, 0) + 1
    return {s: n for s, n in counts.items() if n}
