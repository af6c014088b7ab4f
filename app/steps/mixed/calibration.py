"""The calibration tools of the mixed-cameras step, as plain functions of the pair.

Each returns an :class:`Outcome`: the text to show (rich text, the figures next to the
demo's truth when it is known), whether the tool refused, and the para intrinsics it
recovered. ``truth`` is the demo pair's ``{"para": {"r", "x0", "y0"}, "persp": {"f"}}``
(or None); pixels are ``u,v`` with the origin at the centre of the top-left pixel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.steps.mixed.texts import vs_truth
from core import epipolar as ep


@dataclass(frozen=True)
class Outcome:
    """text: rich text; refused: the tool did not apply; para: recovered intrinsics."""

    text: str
    refused: bool = False
    para: ep.ParaIntrinsics | None = None


def _refused(text: str) -> Outcome:
    return Outcome(text, refused=True)


def _recovered(intr: ep.ParaIntrinsics, how: str, truth: dict | None) -> Outcome:
    t = (truth or {}).get("para") or {}
    lines = [vs_truth(k, getattr(intr, k), t.get(k)) for k in ("r", "x0", "y0")]
    return Outcome(f"<b>Para intrinsics from {how}</b><br>" + "<br>".join(lines), para=intr)


def _para_side_name(para_side: int) -> str:
    return "left" if para_side == 1 else "right"


def from_homography(kinds: tuple[str, str], pairs: np.ndarray, use: np.ndarray, plane,
                    truth: dict | None) -> Outcome:
    """Para intrinsics from the 3×4 homography of one plane's pairs (docs/epipolar.md §4.1–4.2).

    pairs: (N, 4) px; use: (N,) bool, the pairs of ``plane`` to fit (inliers of F).
    """
    para_side = 1 if kinds[0] == "para" else 2 if kinds[1] == "para" else None
    other = kinds[2 - para_side] if para_side else None
    if other not in ("persp", "affine"):
        return _refused("the plane homography needs a para-catadioptric view and a "
                        "perspective or affine view")
    cols_para, cols_other = ((0, 1), (2, 3)) if para_side == 1 else ((2, 3), (0, 1))
    try:
        H = ep.estimate_homography(pairs[use][:, cols_para], pairs[use][:, cols_other], "sturm4")
        intr = ep.para_from_homography(H)
    except ep.EpipolarError as e:
        return _refused(f"plane {plane}: {e}")
    return _recovered(intr, f"the homography of plane {plane} ({int(use.sum())} pairs)", truth)


def from_centre(estimate, para_side: int | None, centre: tuple[float, float],
                truth: dict | None) -> Outcome:
    """Para intrinsics from F and a known image centre (x0, y0) px (e.g. the rim fit)."""
    if para_side is None:
        return _refused("no para-catadioptric view in this pair")
    if estimate is None:
        return _refused("estimate F first")
    try:
        intr = ep.para_from_fundamental_and_centre(estimate.fundamental.F,
                                                   _para_side_name(para_side), *centre)
    except ep.EpipolarError as e:
        return _refused(str(e))
    return _recovered(intr, f"F and the centre ({centre[0]:.1f}, {centre[1]:.1f})", truth)


def from_one_f(estimate, para_side: int | None, truth: dict | None) -> Outcome:
    """Para intrinsics from this F alone: refused with the reason (a one-parameter family)."""
    if para_side is None:
        return _refused("no para-catadioptric view in this pair")
    if estimate is None:
        return _refused("estimate F first")
    try:
        intr = ep.calibrate_para(fundamentals=[(estimate.fundamental.F,
                                                _para_side_name(para_side))])
    except ep.EpipolarError as e:
        return _refused(str(e))
    return _recovered(intr, "F", truth)


def focal_transfer(estimate, kinds: tuple[str, str], para: tuple[float, float, float],
                   principal: tuple[float, float], truth: dict | None) -> Outcome:
    """Perspective focal length px from F and the calibrated para camera (docs/epipolar.md §4.4).

    para: (r, x0, y0) px; principal: (cx, cy) px, the known part of K.
    """
    if set(kinds) != {"para", "persp"}:
        return _refused("the calibration transfer needs a para-catadioptric and a "
                        "perspective view")
    if estimate is None:
        return _refused("estimate F first")
    intr = ep.ParaIntrinsics(*para)
    K_known = np.array([[1.0, 0.0, principal[0]], [0.0, 1.0, principal[1]], [0.0, 0.0, 1.0]])
    try:
        f = ep.focal_from_para(estimate.fundamental.F, intr, K_known,
                               para_side="left" if kinds[0] == "para" else "right")
    except ep.EpipolarError as e:
        return _refused(str(e))
    t = ((truth or {}).get("persp") or {}).get("f")
    sens = ep.focal_sensitivity(estimate.fundamental.F, intr, K_known,
                                para_side="left" if kinds[0] == "para" else "right")
    return Outcome(f"<b>Perspective focal from the para camera</b> (r {intr.r:.2f}, "
                   f"centre ({intr.x0:.2f}, {intr.y0:.2f}))<br>" + vs_truth("f", f, t)
                   + _sensitivity_warning(sens))


SENSITIVITY_LIMIT = 0.01  # relative change of f per px of the para calibration


def _sensitivity_warning(sens: np.ndarray) -> str:
    """A warning when 1 px of error in (r, x0, y0) moves f by more than 1 % (‖∂f/∂p‖ / f):
    the para calibration routes are good to a few px, so f is then unreliable."""
    s = float(np.linalg.norm(sens))
    if s <= SENSITIVITY_LIMIT:
        return ""
    per_px = "without bound" if not np.isfinite(s) else f"by {100 * s:.1f} %"
    return ("<br><span style='color:#ffb347'>⚠ unreliable: 1 px of error in the para "
            f"calibration (r, x0, y0) moves f {per_px}; a para calibration good to a few px "
            "leaves f uncertain by tens of % (this pair's geometry is ill-conditioned for "
            "the transfer)</span>")
