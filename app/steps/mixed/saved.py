"""The mixed-camera step as saved in a session's GUI state, read back with checks.

    {"version": 2, "images": [path1, path2], "kinds": ["para", "persp"],
     "pairs": [[u1, v1, u2, v2], …], "planes": [0, …], "ransac": true, "threshold": 1.5,
     "inputs": {"targets": [spec, …], "centre": [x0, y0], "para": [r, x0, y0],
                "principal": [cx, cy]},
     "results": {"estimate": {"F": [[…]], "inliers": [bool…], "d1": […], "d2": […],
                              "residuals": […], "iterations": n, "time_s": s},
                 "stale": false, "para": [r, x0, y0] | null,
                 "calibration": [rich text, refused], "f_hint": text},
     "truth": {…} | null}

Version 1 (no "version" key) held the pair and the options only. A malformed entry (a
hand-edited or damaged session, an unknown version) is ignored as a whole rather than
half-loaded: :func:`saved_pair` returns None and the reason.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Real

import numpy as np

from core import epipolar as ep

VERSION = 2
INPUT_SIZES = {"centre": 2, "para": 3, "principal": 2}


@dataclass(frozen=True)
class SavedPair:
    """images: up to two paths (None: no image); pairs (N, 4) px; planes (N,) int (−1: none);
    inputs: typed values (keys of INPUT_SIZES and ``targets``); estimate: a PairEstimate or
    None; para: ParaIntrinsics or None; calibration: (text, refused)."""

    images: tuple
    kinds: tuple[str, str]
    pairs: np.ndarray
    planes: np.ndarray
    ransac: bool
    threshold: float
    inputs: dict = field(default_factory=dict)
    estimate: object = None
    stale: bool = False
    para: object = None
    calibration: tuple = ("", False)
    f_hint: str = ""
    truth: dict | None = None


class Malformed(ValueError):
    """A saved entry that does not read back (the reason)."""


def _is_number(x) -> bool:
    return isinstance(x, Real) and not isinstance(x, bool)


def _numbers(x, n: int | None = None, what: str = "values") -> list:
    if not (isinstance(x, list) and all(_is_number(v) for v in x)
            and (n is None or len(x) == n)):
        raise Malformed(f"{what}: expected {n or 'a list of'} numbers")
    return x


def _inputs(d) -> dict:
    if not isinstance(d, dict):
        raise Malformed("inputs: expected a dict")
    out = {k: tuple(float(v) for v in _numbers(d[k], n, k))
           for k, n in INPUT_SIZES.items() if k in d}
    targets = d.get("targets", [])
    if not (isinstance(targets, list) and all(isinstance(t, str) for t in targets)):
        raise Malformed("inputs: targets must be a list of specs")
    return out | ({"targets": list(targets)} if targets else {})


def estimate_dict(est) -> dict:
    """A PairEstimate as plain JSON (lists)."""
    return {"F": est.fundamental.F.tolist(), "inliers": [bool(b) for b in est.inliers],
            "d1": np.asarray(est.d1, float).tolist(), "d2": np.asarray(est.d2, float).tolist(),
            "residuals": np.asarray(est.residuals, float).tolist(),
            "iterations": int(est.iterations), "time_s": float(est.time_s)}


def _estimate(d, kinds):
    if d is None:
        return None
    if not isinstance(d, dict):
        raise Malformed("estimate: expected a dict")
    inl = d.get("inliers")
    if not (isinstance(inl, list) and all(isinstance(b, bool) for b in inl)):
        raise Malformed("estimate: a list of inlier flags expected")
    n = len(inl)
    arrays = [np.array(_numbers(d.get(k), n, k), float) for k in ("d1", "d2", "residuals")]
    F = d.get("F")
    if not (isinstance(F, list) and all(isinstance(r, list) for r in F)):
        raise Malformed("estimate: F must be a list of rows")
    try:
        fund = ep.Fundamental(np.array([_numbers(r, None, "F") for r in F], float),
                              ep.pair_spec(*kinds))
    except (ValueError, ep.EpipolarError) as e:
        raise Malformed(f"estimate: {e}") from None
    it, t = d.get("iterations", 0), d.get("time_s", 0.0)
    return ep.PairEstimate(fund, np.array(inl, bool), *arrays,
                           int(it) if _is_number(it) else 0, float(t) if _is_number(t) else 0.0)


def _results(d, kinds) -> dict:
    if not isinstance(d, dict):
        raise Malformed("results: expected a dict")
    para = d.get("para")
    cal = d.get("calibration", ["", False])
    if not (isinstance(cal, list) and len(cal) == 2 and isinstance(cal[0], str)
            and isinstance(cal[1], bool)):
        raise Malformed("results: calibration must be [text, refused]")
    hint = d.get("f_hint", "")
    return {"estimate": _estimate(d.get("estimate"), kinds),
            "stale": bool(d.get("stale", False)),
            "para": None if para is None else ep.ParaIntrinsics(*_numbers(para, 3, "para")),
            "calibration": (cal[0], cal[1]), "f_hint": hint if isinstance(hint, str) else ""}


def _pair(d: dict, known_kinds) -> tuple:
    kinds, rows = d.get("kinds"), d.get("pairs", [])
    if not (isinstance(kinds, (list, tuple)) and len(kinds) == 2
            and all(isinstance(k, str) and k in known_kinds for k in kinds)):
        raise Malformed("kinds: two known camera kinds expected")
    if not (isinstance(rows, list) and all(isinstance(r, list) and len(r) == 4
                                           and all(_is_number(x) for x in r) for r in rows)):
        raise Malformed("pairs: rows of four numbers expected")
    labels = d.get("planes", [-1] * len(rows))
    if not (isinstance(labels, list) and all(_is_number(x) for x in labels)):
        raise Malformed("planes: numbers expected")
    pairs = np.array(rows, float).reshape(-1, 4)
    planes = (np.array(labels, int) if len(labels) == len(rows) else np.full(len(rows), -1))
    return (kinds[0], kinds[1]), pairs, planes


def saved_pair(d: dict, known_kinds) -> tuple[SavedPair | None, str]:
    """(the saved step of a GUI-state dict, "") or (None, the reason) when it is malformed.
    known_kinds: the camera kinds the step offers."""
    try:
        version = d.get("version", 1)
        if version not in (1, VERSION):
            raise Malformed(f"unknown version {version!r}")
        kinds, pairs, planes = _pair(d, known_kinds)
        inputs = _inputs(d.get("inputs", {}))
        results = _results(d.get("results", {}), kinds)
    except Malformed as e:
        return None, str(e)
    threshold, images, truth = d.get("threshold", 1.5), d.get("images", []), d.get("truth")
    paths = tuple(p if isinstance(p, str) and p else None
                  for p in (images if isinstance(images, list) else [])[:2])
    return SavedPair(paths, kinds, pairs, planes, bool(d.get("ransac", True)),
                     float(threshold) if _is_number(threshold) else 1.5, inputs,
                     truth=truth if isinstance(truth, dict) else None, **results), ""
