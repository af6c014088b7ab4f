"""``raycal sfm CAMERA... --images IMG... -o recon/``: structure from motion across calibrated
cameras (spec §7): SIFT matches filtered by the generic epipolar constraint between every
pair of images, then the motion, the triangulation and the bundle adjustment.

A CAMERA is a session (``S.raycal``: its model in use, or its only calibration) or a model
file (JSON, OpenCV YAML, COLMAP ``cameras.txt``); one per image in order, or one for all.
Writes ``points.ply`` (ASCII), ``poses.json`` (view → world, X = R X_view + t; the world is
view 0's model frame) and ``report.json`` (the degeneracy report, BA iterations and cost
histories, point count, RMS). Bad input exits 2 with a one-line reason.
"""
from __future__ import annotations

from pathlib import Path

from app.cli import UserError
from core.errors import RaycalError


def register(sub) -> None:
    p = sub.add_parser("sfm", help="reconstruct points and poses from images of calibrated cameras")
    p.add_argument("cameras", nargs="+", metavar="SESSION_OR_MODEL",
                   help="one camera per image (in order), or one for all: a session or a model file")
    p.add_argument("--images", nargs="+", required=True, metavar="IMG", help="two or more images")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for the results")
    p.add_argument("--ba", default="ray-point", choices=("ray-point", "reprojection", "both", "none"),
                   help="bundle adjustment (default ray-point; both: side by side, keeps re-projection)")
    p.add_argument("--threshold", type=float, default=2.0, metavar="PX",
                   help="epipolar inlier bound of the matches, pixels (default 2)")
    p.add_argument("--ratio", type=float, default=0.75, help="SIFT ratio test (default 0.75)")
    p.add_argument("--seed", type=int, default=0, help="RANSAC seed (default 0)")
    p.set_defaults(func=run)


def _inputs(args):
    """(models, images): one model per image, grey images (H, W) uint8; UserError when bad."""
    import cv2

    from app.steps.sfm.work import load_camera

    if len(args.images) < 2:
        raise UserError("--images needs two or more images")
    if len(args.cameras) not in (1, len(args.images)):
        raise UserError(f"{len(args.cameras)} cameras for {len(args.images)} images: give one "
                        "camera per image, or one for all")
    if not (args.threshold > 0 and args.threshold < 1e3) or not 0 < args.ratio < 1:
        raise UserError("--threshold must be in (0, 1000) px and --ratio in (0, 1)")
    try:
        loaded = [load_camera(c) for c in args.cameras]
    except RaycalError as e:
        raise UserError(str(e).splitlines()[0]) from None
    models = [m for m, _ in loaded] * (len(args.images) if len(loaded) == 1 else 1)
    images = []
    for path, model in zip(args.images, models):
        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE) if Path(path).is_file() else None
        if img is None:
            raise UserError(f"image {path} does not exist or cannot be read")
        if (img.shape[1], img.shape[0]) != tuple(model.image_size):
            raise UserError(f"image {path} is {img.shape[1]}×{img.shape[0]} px but its camera "
                            f"is {model.image_size[0]}×{model.image_size[1]}")
        images.append(img)
    return models, images


def run(args) -> int:
    from app.commands.common import ProgressBar, write_report
    from core.io.atomic import WriteError
    import numpy as np

    from app.steps.sfm.work import poses_dict, sfm_report
    from core.io.ply import write_ply
    from core.sfm.matching import match_all, tracks_from_pairs
    from core.sfm.reconstruct import Tracks, reconstruct

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise UserError(f"-o {out}: it is a file")
    models, images = _inputs(args)
    try:
        pairs = match_all(images, models, args.ratio, args.threshold, args.seed,
                          progress=ProgressBar("match"))
        tracks = Tracks(*tracks_from_pairs(pairs))
        rec = reconstruct(models, tracks, ba=args.ba, seed=args.seed,
                          progress=ProgressBar("reconstruct"))
    except RaycalError as e:
        raise UserError(str(e).splitlines()[0]) from None
    out.mkdir(parents=True, exist_ok=True)
    report = sfm_report(rec, models, tracks, pairs)
    try:
        write_ply(out / "points.ply", rec.points[np.isfinite(rec.points).all(1)])
    except (WriteError, RaycalError) as e:
        raise UserError(str(e)) from None
    write_report(out / "poses.json", poses_dict(rec, models))
    write_report(out / "report.json", report)
    print(f"{report['n_points']} points, {sum(report['registered'])} of {len(models)} views posed "
          f"({report['motion']['method']}, nullity {report['motion']['nullity']}); wrote {out}/")
    return 0


