"""The Self-calibration step as saved in a session's settings, read back with checks.

    {"version": 1, "image_size": [w, h],
     "sequences": [{"name": "rot1", "kind": "rotation", "paths": [p, …]}, …],
     "flows": {"rot1": {"kind": "rotation", "centre": (2,) | null, "theta": rad | null,
                        "curves": [{"pixels": (n, 2), "hops": b, "closed": b,
                                    "hop_count": x | null, "edited": b,
                                    "fit": {"form": f, "params": (k,) | (m, 2), "rms": px,
                                            "knots": (m + 4,) | null} | null}, …]}},
     "solve": {"report": text, "refused": b, "stale": b,
               "ambiguity": "rotation" | "affine" | null} | absent}

"solve" is the last solve's outcome (its report as shown, whether it was refused, whether
the curves were edited since, the ambiguity of its rays); absent before any solve, and in
sessions saved before it was kept (still version 1).

Arrays stay numpy arrays (the session writer keeps them in its sidecar). A malformed
entry (a hand-edited or damaged session, an unknown version) is refused whole:
:func:`read_step` raises :class:`Malformed` with the reason.
"""
from __future__ import annotations

from dataclasses import dataclass
from numbers import Real

import numpy as np

from core.selfcal.errors import SelfCalibrationError
from core.selfcal.flow_curves import CURVE_FORMS, MOTION_KINDS, CurveFit, FlowCurve, MotionFlow

VERSION = 1


@dataclass(frozen=True)
class Sequence:
    """One motion's image sequence: name, kind (rotation / translation), image paths
    (empty for a simulated one)."""

    name: str
    kind: str
    paths: tuple[str, ...] = ()


class Malformed(ValueError):
    """A saved entry that does not read back (the reason)."""


def _num(x, what: str, none: bool = False):
    if x is None and none:
        return None
    if not isinstance(x, Real) or isinstance(x, bool) or not np.isfinite(x):
        raise Malformed(f"{what}: a finite number expected")
    return float(x)


def _array(x, what: str, cols: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(x, float)
    except (TypeError, ValueError):
        raise Malformed(f"{what}: numbers expected") from None
    if cols is not None and (a.ndim != 2 or a.shape[1] != cols):
        raise Malformed(f"{what}: an (n, {cols}) array expected")
    if not np.isfinite(a).all():
        raise Malformed(f"{what}: finite numbers expected")
    return a


def _flag(d: dict, key: str) -> bool:
    v = d.get(key, False)
    if not isinstance(v, bool):
        raise Malformed(f"{key}: true or false expected")
    return v


def curve_dict(c: FlowCurve) -> dict:
    fit = None if c.fit is None else {
        "form": c.fit.form, "params": np.asarray(c.fit.params, float), "rms": float(c.fit.rms),
        "knots": None if c.fit.knots is None else np.asarray(c.fit.knots, float)}
    return {"pixels": np.asarray(c.pixels, float), "hops": c.hops, "closed": c.closed,
            "hop_count": c.hop_count, "edited": c.edited, "fit": fit}


def flow_dict(f: MotionFlow) -> dict:
    return {"kind": f.kind, "centre": None if f.centre is None else np.asarray(f.centre, float),
            "theta": f.theta, "curves": [curve_dict(c) for c in f.curves]}


@dataclass(frozen=True)
class Solve:
    """The last solve's outcome: report text, refused, stale (curves edited since),
    ambiguity (``"rotation"``, ``"affine"``, None when refused)."""

    report: str
    refused: bool = False
    stale: bool = False
    ambiguity: str | None = None


AMBIGUITIES = ("rotation", "affine")


def step_dict(image_size, sequences, flows: dict, solve: Solve | None = None) -> dict:
    """The step's state (image size (w, h) or None, [Sequence], name → MotionFlow, the
    last solve or None)."""
    out = {"version": VERSION, "image_size": None if image_size is None else list(image_size),
           "sequences": [{"name": s.name, "kind": s.kind, "paths": list(s.paths)} for s in sequences],
           "flows": {name: flow_dict(f) for name, f in flows.items()}}
    if solve is not None:
        out["solve"] = {"report": solve.report, "refused": solve.refused, "stale": solve.stale,
                        "ambiguity": solve.ambiguity}
    return out


def read_solve(d: dict) -> Solve | None:
    """The last solve of a saved step dict (read by :func:`read_step` first), None if it
    has none; Malformed if its entry is bad."""
    e = d.get("solve")
    if e is None:
        return None
    if not (isinstance(e, dict) and isinstance(e.get("report"), str)):
        raise Malformed("solve: a dict with the report text expected")
    amb = e.get("ambiguity")
    refused = _flag(e, "refused")
    if amb not in AMBIGUITIES + (None,) or (amb is None) != refused:
        raise Malformed(f"solve: ambiguity {amb!r} does not fit refused = {refused}")
    return Solve(e["report"], refused, _flag(e, "stale"), amb)


def _fit(d) -> CurveFit | None:
    if d is None:
        return None
    if not isinstance(d, dict) or d.get("form") not in CURVE_FORMS:
        raise Malformed(f"fit: a form among {', '.join(CURVE_FORMS)} expected")
    knots = d.get("knots")
    return CurveFit(d["form"], _array(d.get("params"), "fit params"), _num(d.get("rms"), "fit rms"),
                    knots=None if knots is None else _array(knots, "fit knots"))


def _curve(d, motion: str) -> FlowCurve:
    if not isinstance(d, dict):
        raise Malformed("curve: a dict expected")
    return FlowCurve(_array(d.get("pixels"), "curve pixels", 2), motion, hops=_flag(d, "hops"),
                     closed=_flag(d, "closed"), hop_count=_num(d.get("hop_count"), "hop count", True),
                     fit=_fit(d.get("fit")), edited=_flag(d, "edited"))


def _flow(name: str, d) -> MotionFlow:
    if not isinstance(d, dict) or d.get("kind") not in MOTION_KINDS:
        raise Malformed(f"flow {name}: a kind among {', '.join(MOTION_KINDS)} expected")
    centre = d.get("centre")
    centre = None if centre is None else _array(centre, "centre").reshape(-1)
    if centre is not None and centre.shape != (2,):
        raise Malformed(f"flow {name}: the centre must be two numbers")
    curves = d.get("curves", [])
    if not isinstance(curves, list):
        raise Malformed(f"flow {name}: a list of curves expected")
    return MotionFlow(name, d["kind"], tuple(_curve(c, name) for c in curves), centre=centre,
                      theta=_num(d.get("theta"), "theta", True))


def _sequence(d) -> Sequence:
    if not (isinstance(d, dict) and isinstance(d.get("name"), str) and d["name"]
            and d.get("kind") in MOTION_KINDS):
        raise Malformed("sequence: a name and a kind among rotation, translation expected")
    paths = d.get("paths", [])
    if not (isinstance(paths, list) and all(isinstance(p, str) for p in paths)):
        raise Malformed(f"sequence {d['name']}: paths must be a list of strings")
    return Sequence(d["name"], d["kind"], tuple(paths))


def read_step(d) -> tuple[tuple[int, int] | None, list[Sequence], dict]:
    """(image size or None, [Sequence], name → MotionFlow) of a saved dict; Malformed if bad."""
    if not isinstance(d, dict) or d.get("version") != VERSION:
        raise Malformed(f"unknown version {d.get('version') if isinstance(d, dict) else d!r}")
    size = d.get("image_size")
    if size is not None:
        if not (isinstance(size, list) and len(size) == 2 and all(
                isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
            raise Malformed("image_size: two positive integers expected")
        size = (size[0], size[1])
    seqs, flows = d.get("sequences", []), d.get("flows", {})
    if not isinstance(seqs, list) or not isinstance(flows, dict):
        raise Malformed("sequences must be a list and flows a dict")
    sequences = [_sequence(s) for s in seqs]
    names = [s.name for s in sequences]
    if len(set(names)) != len(names) or not set(flows) <= set(names):
        raise Malformed("sequence names must be unique and every flow must have one")
    try:
        return size, sequences, {name: _flow(name, f) for name, f in flows.items()}
    except SelfCalibrationError as e:      # the data objects' own checks
        raise Malformed(str(e)) from None
