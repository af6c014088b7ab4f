"""``raycal simulate``: synthetic correspondences, ground truth and images for any camera type.

    raycal simulate --camera fisheye --grids 8 --noise 0.3 --seed 1 -o sim/
    raycal simulate --camera rig --grids 5 --noise 0.01 --dense -o sim_dense/

Writes into DIR:

* ``correspondences.csv`` — ``image,u,v,X,Y,Z,point_id``, one row per observation,
  floats at full precision (the import format of ``raycal import-matches``); with
  ``--dense`` without ``point_id``: a dense observation's id names its pixel, not a
  target point, and the format's ``point_id`` is one target point in every image;
* ``ground_truth.json`` — the camera (``to_dict()``, type, kind, centre or axis), the
  target, the true poses per image (``R``, ``t``: ``X = R X_target + t``), noise,
  outlier flags (indices of outlier rows per image), mode and seed;
* ``images/gridNN.png`` — the board rendered through the camera by
  ``core.sim.render`` (by default for chessboard and ChArUco targets;
  ``--no-images`` skips it).

``--noise`` is σ in pixels for sparse observations, and in target units on the
target coordinates with ``--dense`` (per-pixel matches, as coded patterns give).
"""
from __future__ import annotations

import csv
import json
import os

import numpy as np

from app.cli import UserError

DEFAULT_TARGET = "chessboard:9x6:1"


def register(sub) -> None:
    p = sub.add_parser("simulate", help="synthetic correspondences, ground truth and images")
    p.add_argument("--camera", required=True, metavar="TYPE",
                   help="camera type: pinhole, fisheye, parabolic, hyperbolic, spherical, "
                        "spherical-axial, hyperbolic-offaxis, stereo, rig, pushbroom")
    p.add_argument("--grids", default="6", metavar="N", help="number of target poses (6)")
    p.add_argument("--noise", default="0", metavar="SIGMA",
                   help="noise σ: px (sparse) or target units (--dense) (0)")
    p.add_argument("--seed", default="0", metavar="K", help="random seed (0)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    p.add_argument("--dense", action="store_true", help="per-pixel observations")
    p.add_argument("--dense-step", default="8", metavar="PX",
                   help="pixel spacing of the dense pixel set (8)")
    p.add_argument("--outliers", default="0", metavar="F",
                   help="fraction of outlier observations per image, sparse only (0)")
    p.add_argument("--mode", default="general",
                   help="poses: general, translation, rotation, coplanar, parallel, inplane")
    p.add_argument("--target", default=DEFAULT_TARGET, metavar="SPEC",
                   help=f"planar target spec ({DEFAULT_TARGET})")
    p.add_argument("--size", default="640x480", metavar="WxH", help="image size (640x480)")
    img = p.add_mutually_exclusive_group()
    img.add_argument("--images", dest="images", action="store_const", const=True,
                     help="render board images (the default for chessboard and ChArUco targets)")
    img.add_argument("--no-images", dest="images", action="store_const", const=False,
                     help="do not render images")
    p.set_defaults(func=run, images=None)


def _number(text: str, what: str, kind=float, lo=None, hi=None, lo_open=False, hi_open=False):
    try:
        v = kind(text)
    except (TypeError, ValueError):
        raise UserError(f"{what} must be a{'n integer' if kind is int else ' number'}, "
                        f"got {text!r}") from None
    if kind is float and not np.isfinite(v):
        raise UserError(f"{what} must be finite, got {text!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise UserError(f"{what} must be {'>' if lo_open else '>='} {lo}, got {text}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise UserError(f"{what} must be {'<' if hi_open else '<='} {hi}, got {text}")
    return v


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    if len(parts) != 2:
        raise UserError(f"--size must be WxH, got {text!r}")
    from core.limits import LimitError, check_image_size

    w = _number(parts[0], "image width", int, lo=16)
    h = _number(parts[1], "image height", int, lo=16)
    try:
        return check_image_size((w, h), "--size")
    except LimitError as e:
        raise UserError(str(e)) from None


def _checked_options(args):
    """(grids, noise, seed, outliers, dense step, size, target) from the arguments;
    UserError with a one-line reason for any bad one."""
    from core.limits import MAX_NOISE, MAX_SIM_OBSERVATIONS, LimitError, check_count
    from core.sim import CAMERA_TYPES, MODES
    from core.targets import TargetError, parse_target

    if args.camera not in CAMERA_TYPES:
        raise UserError(f"unknown camera type {args.camera!r}; known: {', '.join(CAMERA_TYPES)}")
    if args.mode not in MODES:
        raise UserError(f"unknown pose mode {args.mode!r}; known: {', '.join(MODES)}")
    grids = _number(args.grids, "--grids", int, lo=1, hi=500)
    noise = _number(args.noise, "--noise", float, lo=0.0)
    seed = _number(args.seed, "--seed", int, lo=0)
    outliers = _number(args.outliers, "--outliers", float, lo=0.0, hi=1.0, hi_open=True)
    step = _number(args.dense_step, "--dense-step", float, lo=0.0, lo_open=True)
    size = _size(args.size)
    if args.dense and outliers > 0:
        raise UserError("--outliers applies to sparse observations, not --dense")
    if noise > MAX_NOISE:
        raise UserError(f"--noise {noise:g} is too large: at most {MAX_NOISE:g} "
                        "(core/limits.py)")
    per_grid = _dense_count(size, step) if args.dense else None
    try:
        target = parse_target(args.target)
    except TargetError as e:
        raise UserError(str(e)) from None
    if not target.planar:
        raise UserError(f"target {args.target} is not planar; simulate needs a planar target")
    try:
        if per_grid is not None:
            check_count(per_grid * grids, MAX_SIM_OBSERVATIONS,
                        f"dense observations ({grids} grids x {per_grid} pixels at "
                        f"--dense-step {step:g})")
        else:
            check_count(len(target.points) * grids, MAX_SIM_OBSERVATIONS,
                        f"observations ({grids} grids x {len(target.points)} target points)")
    except LimitError as e:
        raise UserError(str(e)) from None
    return grids, noise, seed, outliers, step, size, target


def _dense_count(size, step: float) -> int:
    """How many pixels the dense set of one grid has (as ``_observe`` builds it),
    computed without building it."""
    w, h = size
    return int(np.ceil((w - 0.5) / step)) * int(np.ceil((h - 0.5) / step))


def _wants_images(args, target) -> bool:
    """Render board images? By default for chessboard and ChArUco targets."""
    if args.images is None or args.images:
        if target.kind in ("chessboard", "charuco"):
            return True
        if args.images:
            raise UserError(f"cannot render a {target.kind} target; use --no-images")
    return False


def _observe(camera, R, t, target, size, noise, seed, outliers, step, dense: bool):
    """The simulated scene: dense per-pixel matches every ``step`` px, or the target's
    points seen with ``noise`` px and an ``outliers`` fraction of gross errors."""
    from core.sim import observe_dense, observe_sparse

    if dense:
        w, h = size
        uu, vv = np.meshgrid(np.arange(0.0, w - 0.5, step), np.arange(0.0, h - 0.5, step))
        pixels = np.column_stack([uu.ravel(), vv.ravel()])
        lo, hi = target.points.min(axis=0), target.points.max(axis=0)
        return observe_dense(camera, pixels, R, t, noise=noise, seed=seed + 2,
                             extent=(lo[0], lo[1], hi[0], hi[1]), target=target.spec)
    return observe_sparse(camera, target.ids, target.points, R, t, noise_px=noise,
                          outlier_fraction=outliers, seed=seed + 2, target=target.spec)


def _in_image(scene, size):
    """The scene without the observations that noise or an outlier displacement moved off
    the sensor (a detector cannot report them, and ``import-matches --size`` refuses them)."""
    from dataclasses import replace

    from core.matches import ImageMatches, MatchSet

    w, h = size
    ms = MatchSet(target=scene.matches.target, image_size=scene.matches.image_size)
    per_image = {k: {} for k in ("outlier", "true_pixels", "true_points", "true_origins",
                                 "true_directions")}
    for iid in scene.image_ids():
        im = scene.matches[iid]
        u, v = im.pixels[:, 0], im.pixels[:, 1]
        keep = (u >= -0.5) & (u <= w - 0.5) & (v >= -0.5) & (v <= h - 0.5)
        ms.add_image(ImageMatches.new(iid, im.pixels[keep], im.point_ids[keep], im.points[keep]))
        for k, d in per_image.items():
            d[iid] = getattr(scene, k)[iid][keep]
    return replace(scene, matches=ms, **per_image)


def _ground_truth(args, camera, scene, target, size, noise, outliers, seed) -> dict:
    from core.sim import camera_geometry

    geom = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
            for k, v in camera_geometry(camera).items()}
    return {
        "camera_type": args.camera, "camera": camera.to_dict(), **geom,
        "image_size": list(size), "target": target.spec, "mode": args.mode,
        "dense": bool(args.dense), "noise": noise,
        "noise_unit": "target" if args.dense else "px", "outlier_fraction": outliers,
        "seed": seed,
        "grids": [{"image": iid, "R": scene.R[k].tolist(), "t": scene.t[k].tolist(),
                   "n_observations": int(len(scene.matches[iid])),
                   "outliers": np.flatnonzero(scene.outlier[iid]).tolist()}
                  for k, iid in enumerate(scene.image_ids())],
    }


def _render_images(folder: str, camera, scene, target, size, seed) -> int:
    """Render every grid of ``scene`` into ``folder/images``; returns how many."""
    import cv2

    from app.commands.common import ProgressBar
    from core.sim.render import render_board

    bar = ProgressBar("render")
    os.makedirs(os.path.join(folder, "images"), exist_ok=True)
    ids = scene.image_ids()
    for k, iid in enumerate(ids):
        image = render_board(camera, scene.R[k], scene.t[k], target, size, supersample=3,
                             blur_sigma=0.5, noise_sigma=1.0, seed=seed + 3 + k)[0]
        cv2.imwrite(os.path.join(folder, "images", f"{iid}.png"), image)
        bar(k + 1, len(ids), iid)
    return len(ids)


def run(args) -> int:
    from core.models import ModelError
    from core.sim import PoseError, make_camera, random_poses

    grids, noise, seed, outliers, step, size, target = _checked_options(args)
    want_images = _wants_images(args, target)
    if os.path.exists(args.output) and not os.path.isdir(args.output):
        raise UserError(f"output {args.output} exists and is not a folder")
    try:
        camera = make_camera(args.camera, image_size=size, seed=seed)
        R, t = random_poses(camera, target.points, grids, seed=seed + 1, mode=args.mode)
    except (PoseError, ModelError) as e:
        raise UserError(str(e)) from None
    scene = _in_image(_observe(camera, R, t, target, size, noise, seed, outliers, step,
                               args.dense), size)
    for iid in scene.image_ids():
        im = scene.matches[iid]
        if not (np.isfinite(im.pixels).all() and np.isfinite(im.points).all()):
            raise UserError(f"the simulated observations of {iid} are not finite "
                            f"(--noise {noise:g} too large for this scene?)")
    os.makedirs(args.output, exist_ok=True)
    write_correspondences(os.path.join(args.output, "correspondences.csv"), scene,
                          point_ids=not args.dense)
    with open(os.path.join(args.output, "ground_truth.json"), "w") as f:
        json.dump(_ground_truth(args, camera, scene, target, size, noise, outliers, seed), f, indent=1)
    n_img = _render_images(args.output, camera, scene, target, size, seed) if want_images else 0
    n_obs = sum(len(scene.matches[i]) for i in scene.image_ids())
    print(f"simulate: {args.camera} ({camera.kind}), {grids} grids, {n_obs} observations"
          f"{f', {n_img} images' if n_img else ''} -> {args.output}")
    return 0


def write_correspondences(path: str, scene, point_ids: bool = True) -> None:
    """The scene's observations as a correspondences CSV (full float precision);
    ``point_ids``: write the target point ids (False for dense scenes)."""
    with open(path, "w", newline="") as f:
        wr = csv.writer(f)
        wr.writerow(["image", "u", "v", "X", "Y", "Z"] + (["point_id"] if point_ids else []))
        for iid in scene.image_ids():
            im = scene.matches[iid]
            for (u, v), (X, Y, Z), pid in zip(im.pixels, im.points, im.point_ids):
                wr.writerow([iid, repr(float(u)), repr(float(v)), repr(float(X)),
                             repr(float(Y)), repr(float(Z))] + ([int(pid)] if point_ids else []))
