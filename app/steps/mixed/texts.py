"""What the mixed-cameras step names and says: the camera kinds it offers, the status of
a pair, and its sentences — F summaries, catalogue entries, pair descriptions,
calibration figures against the truth (plain functions returning Qt rich text)."""
from __future__ import annotations

import re

import numpy as np

#: (label, core.epipolar kind) of the cameras the step offers
KINDS = (("Perspective", "persp"), ("Affine", "affine"), ("Para-catadioptric", "para"),
         ("Hyperbolic catadioptric", "hyper"), ("Division distortion", "division"))
KIND_LABEL = dict((k, label) for label, k in KINDS)
LIFT_NAME = {"plain": "plain", "sturm4": "Sturm 4-lift", "veronese6": "Veronese 6-lift"}
#: status of a pair: not estimated yet, inlier or outlier of the last F
UNKNOWN, INLIER, OUTLIER = 0, 1, 2
CURVE_NAME = {"line": "line", "circle": "circle", "conic": "conic",
              "line_pair": "line pair (forward and backward lines)"}


def plain(text: str) -> str:
    """Rich text as one plain line (tags removed, white space collapsed)."""
    return re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", text)).strip()


def spec_line(spec) -> str:
    """One line on a ``core.epipolar.PairSpec``: size, liftings, rank, dof, minimum count."""
    dof = f", {spec.dof} dof" if spec.dof is not None else ""
    return (f"F {spec.shape[0]}×{spec.shape[1]} ({LIFT_NAME[spec.lift1]} · "
            f"{LIFT_NAME[spec.lift2]}), rank {spec.rank}{dof}, ≥ {spec.min_n} pairs — "
            f"{spec.source}")


def f_summary(s: dict) -> str:
    """Rich text of ``PairEstimate.summary()``: size, rank gap, inliers, distances, epipoles."""
    sv = s["singular_values"]
    gap = sv[s["rank"]] / sv[0] if len(sv) > s["rank"] else 0.0
    eps = []
    for i in (1, 2):
        pts = s[f"epipoles{i}"]
        eps.append(", ".join(f"({u:.1f}, {v:.1f})" for u, v in pts) if pts else "at infinity")
    it = f" after {s['iterations']} RANSAC iterations" if s["iterations"] else ""
    return (f"<b>F {s['shape'][0]}×{s['shape'][1]}</b> ({s['pair']}), rank {s['rank']}"
            f" (σ<sub>{s['rank'] + 1}</sub>/σ<sub>1</sub> = {gap:.1e})<br>"
            f"<b>{s['n_inliers']} / {s['n']} inliers</b>{it}<br>"
            f"epipolar distance: <b>RMS {s['rms_px']:.3f} px</b>, median "
            f"{s['median_px']:.3f} px, max {s['max_px']:.3f} px (inliers)<br>"
            f"image 1 RMS {s['rms_image1_px']:.3f} px · image 2 RMS {s['rms_image2_px']:.3f} px<br>"
            f"epipoles in image 1: {eps[0]}<br>epipoles in image 2: {eps[1]}<br>"
            f"σ = " + ", ".join(f"{x:.3g}" for x in sv))


def vs_truth(key: str, value: float, truth: float | None) -> str:
    """``key = value px``, with the error against the true value when there is one."""
    if truth is None:
        return f"{key} = {value:.2f} px"
    return (f"{key} = {value:.2f} px (true {truth:.2f}: {value - truth:+.2f} px, "
            f"{100 * (value - truth) / truth:+.1f} %)")


def count_line(n: int, outliers: int, planes: int, stale: bool) -> str:
    """``N pairs · k outliers · p planes · changed since F`` (empty parts left out)."""
    return (f"{n} pairs" + (f" · {outliers} outliers" if outliers else "")
            + (f" · {planes} planes" if planes else "") + (" · changed since F" if stale else ""))


def pair_line(index: int, pair: np.ndarray, status: int, plane: int, resid: float) -> str:
    """One line on pair ``index``: (4,) px, its status, plane and epipolar distance px."""
    res = f", epipolar distance {resid:.3f} px" if np.isfinite(resid) else ""
    st = {UNKNOWN: "", INLIER: " (inlier)", OUTLIER: " (outlier)"}[int(status)]
    pl = f", plane {plane}" if plane >= 0 else ""
    return (f"pair {index}{st}: ({pair[0]:.1f}, {pair[1]:.1f}) ↔ "
            f"({pair[2]:.1f}, {pair[3]:.1f}){pl}{res}")
