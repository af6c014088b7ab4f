"""Where the detections fall over the sensor — the figures of the coverage map shown by
Images & target, Detection review and Calibration diagnostics (no widgets).

    got = detections_coverage(state.matches, cal, cell_px=40)
    got.coverage.warning            # "no observations near the corners: …" or None
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from core.calib.imagemaps import Coverage, calibrated_outline, coverage


class CoverageView(NamedTuple):
    """coverage: the accepted images' active detections per cell; image_size (w, h) px;
    outline: (fraction of the image calibrated, outlines (K, 2) px) of a model, or None;
    pixels (N, 2): the detections."""

    coverage: Coverage
    image_size: tuple
    outline: tuple | None
    pixels: np.ndarray


def detections_coverage(matches, cal, cell_px: float) -> CoverageView | None:
    """The coverage of ``matches`` with the calibrated area of ``cal`` (None: no model);
    None when the image size is unknown."""
    size = tuple(matches.image_size or ())
    if len(size) != 2:
        return None
    ims = matches.accepted()
    pix = np.vstack([im.pixels[im.active_mask] for im in ims]) if ims else np.zeros((0, 2))
    outline = calibrated_outline(cal.model) if cal is not None else None
    return CoverageView(coverage(pix, size, cell_px), size, outline, pix)
