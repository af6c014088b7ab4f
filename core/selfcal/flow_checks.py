"""Degenerate and restricted motions for flow-curve self-calibration (docs/algorithms.md
§8, §10.2, §10.4 items 6–7): which algorithm the motions allow, refused with the reason
(:class:`SelfCalibrationError`, one line) or warned.

    plan = plan_motions(motions, image_size)     # Plan(algorithm, rot1, rot2, translations, warnings)

* two rotations about different axes + ≥ 1 translation → ``"metric"`` (rotation 1: the
  first rotation given with a closed flow curve; rotation 2: the other one whose centre
  pixel is farthest from p₁);
* ≥ 4 translations with FOEs in the image, no 3 with collinear directions → ``"affine"``
  (warned: rays only up to a 3×3 transform);
* refused: no motion, a single rotation axis, rotations with (nearly) parallel axes, no
  closed flow curve, two rotations without a translation, fewer than 4 usable
  translations, FOEs outside the image, collinear translation directions, too few curves.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import Sequence

import numpy as np

from .errors import SelfCalibrationError
from .flow_affine import foe_fit, on_curve
from .flow_crossings import CurveSpline
from .flow_curves import MotionFlow

#: centre pixels of two rotations closer than this (px) mean (nearly) parallel axes
PARALLEL_PX = 3.0
#: an inter-axis angle below this (rad) is warned about (h and d ill-conditioned)
SMALL_ALPHA = np.radians(3.0)


@dataclass(frozen=True)
class Plan:
    """The algorithm the motions allow and its inputs; warnings: reasons to be careful."""

    algorithm: str
    rot1: MotionFlow | None
    rot2: MotionFlow | None
    translations: tuple[MotionFlow, ...]
    warnings: tuple[str, ...]


def _in_image(p, image_size) -> bool:
    if p is None:
        return False
    p = np.asarray(p, float)
    w, h = image_size
    return bool(np.isfinite(p).all() and -0.5 <= p[0] <= w - 0.5 and -0.5 <= p[1] <= h - 0.5)


def _validate(motions: Sequence[MotionFlow]) -> None:
    if not motions:
        raise SelfCalibrationError("no motions given")
    names = [m.name for m in motions]
    if len(set(names)) != len(names):
        raise SelfCalibrationError(f"motion names must be distinct, got {', '.join(names)}")
    for m in motions:                   # kinds and pixels are checked by the data objects
        if not m.curves:
            raise SelfCalibrationError(f"motion {m.name!r} has no flow curves")


def _n_closed(m: MotionFlow) -> int:
    return sum(1 for c in m.curves if c.closed and c.hops and c.hop_count)


def _metric(rots: list[MotionFlow], trans: list[MotionFlow], image_size) -> Plan:
    warn = []
    centred = [r for r in rots if _in_image(r.centre, image_size)]
    if len(centred) < 2:
        names = ", ".join(r.name for r in rots if r not in centred)
        raise SelfCalibrationError(f"rotation(s) {names}: the axis does not pierce the image "
                                   "(no centre pixel); two are needed")
    closed = [r for r in centred if _n_closed(r)]
    if not closed:
        raise SelfCalibrationError("no rotation has a closed flow curve: Θ is unknown (the axis "
                                   "must pierce the image and a curve go once around it)")
    rot1 = closed[0]
    p1 = np.asarray(rot1.centre, float)
    rot2 = max((r for r in centred if r is not rot1),
               key=lambda r: np.linalg.norm(np.asarray(r.centre, float) - p1))
    gap = float(np.linalg.norm(np.asarray(rot2.centre, float) - p1))
    if gap < PARALLEL_PX:
        raise SelfCalibrationError(f"rotations {rot1.name!r} and {rot2.name!r} have (nearly) parallel "
                                   f"axes: their centre pixels are {gap:.2f} px apart")
    if len(rots) > 2:
        warn.append(f"{len(rots)} rotations: only {rot1.name!r} and {rot2.name!r} are used")
    if sum(1 for c in rot1.curves if c.hops) < 2:
        raise SelfCalibrationError(f"too few flow curves: rotation {rot1.name!r} has fewer than 2 hop chains")
    if sum(len(t.curves) for t in trans) < 2:
        raise SelfCalibrationError("too few flow curves: the translations have fewer than 2 in all")
    return Plan("metric", rot1, rot2, tuple(trans), tuple(warn))


def collinear(translations: Sequence[MotionFlow]) -> list[tuple[str, str, str]]:
    """Triples of translations whose directions are coplanar ("collinear" FOEs at
    infinity): a flow curve of one passes through the FOEs of two others, within the
    noise (:func:`.flow_affine.on_curve`, the FOEs refit from their curves)."""
    splines = [[CurveSpline.smoothed(c) for c in t.curves if len(c.pixels) >= 3] for t in translations]
    foes = [foe_fit(sp, t.centre) for sp, t in zip(splines, translations)]
    out = set()
    for i, own in enumerate(splines):
        for sp in own:
            on = [j for j, (f, cov) in enumerate(foes) if j != i and on_curve(sp, f, cov)]
            for j, k in combinations(on, 2):
                out.add(tuple(sorted((i, j, k))))
    return [tuple(translations[a].name for a in trip) for trip in sorted(out)]


def _affine(trans: list[MotionFlow], image_size, warn: list) -> Plan:
    if len(trans) < 4:
        raise SelfCalibrationError(f"only {len(trans)} translation(s) and no two rotations: the affine "
                                   "calibration needs 4 translations, no 3 with collinear directions")
    inside = [t for t in trans if _in_image(t.centre, image_size)]
    if len(inside) < 4:
        out = ", ".join(t.name for t in trans if t not in inside)
        raise SelfCalibrationError(f"the focus of expansion of {out} is outside the image (or unknown): "
                                   "the affine calibration needs 4 FOEs in the image")
    bad = collinear(inside)
    for quad in combinations(inside, 4):
        names = {t.name for t in quad}
        if not any(set(trip) <= names for trip in bad):
            rest = [t for t in inside if t not in quad]
            if bad:
                warn.append(f"translations {', '.join(bad[0])} have collinear directions; "
                            f"the basis uses {', '.join(sorted(names))}")
            warn.append("only pure translations: the rays are recovered up to a 3×3 affine "
                        "transform (spec §10.4 item 6)")
            return Plan("affine", None, None, tuple(quad) + tuple(rest), tuple(warn))
    raise SelfCalibrationError(f"translations {', '.join(bad[0])} have collinear directions; "
                               "no 4 translations with no 3 collinear")


def plan_motions(motions: Sequence[MotionFlow], image_size) -> Plan:
    """The algorithm for these motions, or SelfCalibrationError with the reason."""
    _validate(motions)
    rots = [m for m in motions if m.kind == "rotation"]
    trans = [m for m in motions if m.kind == "translation"]
    if len(rots) >= 2 and trans:
        return _metric(rots, trans, image_size)
    if len(rots) >= 2:
        raise SelfCalibrationError("two rotations without a translation: the cone offsets are not "
                                   "fixed; add a pure translation")
    if rots and len(trans) < 4:
        raise SelfCalibrationError(f"a single rotation axis ({rots[0].name!r}): the metric algorithm "
                                   "needs two rotations about different axes and a translation "
                                   "(spec §10.4 item 7)")
    warn = [f"a single rotation axis ({rots[0].name!r}) is not used"] if rots else []
    return _affine(trans, image_size, warn)


def metric_warnings(alpha: float) -> list[str]:
    """Warnings on a metric result: a small inter-axis angle."""
    if alpha < SMALL_ALPHA:
        return [f"the rotation axes are nearly parallel (α = {np.degrees(alpha):.2f}°): h and d are "
                "ill-conditioned"]
    return []
