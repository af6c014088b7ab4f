"""Calibration targets and their detection in images.

    from core.targets import parse_target, detect_image, detect_images
    board = parse_target("chessboard:9x6:25mm")
    ms = detect_images(paths, board, progress=cb, cancel=flag)   # MatchSet

See :mod:`core.targets.targets` (spec strings, point layouts),
:mod:`core.targets.detect` (strategies, statuses, quality figures),
:mod:`core.targets.chessboard` (OpenCV's finders, corner labelling) and
:mod:`core.targets.refine` (sub-pixel corners with a standard error each). Residual-outlier
flags after calibration are set by :mod:`core.calib.outliers`.
"""
from core.targets.chessboard import canonical_grid
from core.targets.detect import (STATUSES, USABLE, DetectOptions, detect_image, detect_images,
                                 image_ids_for, start_workers, stop_workers, summary)
from core.targets.imageio import IMAGE_SUFFIXES, ImageError, load_gray
from core.targets.refine import Refined, refine_grid
from core.targets.targets import (Charuco, Chessboard, CircleGrid, PointTarget, Target,
                                  TargetError, charuco, chessboard, circle_grid, parse_target,
                                  point_target, read_point_target)

__all__ = [
    "STATUSES", "USABLE", "DetectOptions", "canonical_grid", "detect_image", "detect_images",
    "image_ids_for", "start_workers", "stop_workers", "summary", "IMAGE_SUFFIXES", "ImageError",
    "load_gray", "Refined",
    "refine_grid", "Charuco", "Chessboard",
    "CircleGrid", "PointTarget", "Target", "TargetError", "charuco", "chessboard",
    "circle_grid", "parse_target", "point_target", "read_point_target",
]
