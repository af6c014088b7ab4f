"""A reconstruction and its tracks as a JSON-ready tree of numbers, strings and numpy
arrays, and back with checks (the session stores the arrays in its sidecar,
:mod:`core.io.session`).

    d = reconstruction_dict(rec, tracks)            # {"version": 1, "tracks": …, "R": …, …}
    rec, tracks = reconstruction_from_dict(d)       # SfmError (one line) if malformed or newer

The tree holds every field of :class:`~core.sfm.reconstruct.Reconstruction` (its
motion and bundle results as sub-dicts) and the tracks it was computed from, so the
figures, the 3D view and the exports need nothing else. Shapes are checked against each
other (V views, P points, M observations); a tree of a newer ``version`` is refused
with "saved by a newer Raycal".
"""
from __future__ import annotations

from numbers import Integral, Real

import numpy as np

from .bundle import BundleResult
from .errors import SfmError
from .motion import RelativeMotion
from .reconstruct import Reconstruction, Tracks

VERSION = 1
_MOTION = ("R", "t", "inliers")
_BUNDLE = ("R", "t", "points", "history", "residuals", "ray_origins", "ray_directions")
_RECON = ("R", "t", "points", "point_ids", "n_obs", "registered", "linear_R", "linear_t",
          "linear_points", "used", "adjusted")


def reconstruction_dict(rec: Reconstruction, tracks: Tracks) -> dict:
    """The tree of ``rec`` and the ``tracks`` it was reconstructed from (module docstring)."""
    mo = rec.motion
    return {
        "version": VERSION,
        "tracks": {"view": tracks.view, "point": tracks.point, "pixel": tracks.pixel},
        **{k: getattr(rec, k) for k in _RECON if getattr(rec, k) is not None},
        "scale_known": bool(rec.scale_known), "warnings": list(rec.warnings),
        "motion": {**{k: getattr(mo, k) for k in _MOTION}, "scale_known": bool(mo.scale_known),
                   "nullity": int(mo.nullity), "method": mo.method,
                   "warnings": list(mo.warnings)},
        "bundles": {name: {**{k: getattr(b, k) for k in _BUNDLE if getattr(b, k) is not None},
                           "iterations": int(b.iterations), "rms": float(b.rms),
                           "rms_start": float(b.rms_start), "nfev": int(b.nfev),
                           "method": b.method, "success": bool(b.success),
                           "message": b.message}
                    for name, b in rec.bundles.items()},
    }


def _array(d: dict, key: str, shape: tuple, kind: str, where: str, optional: bool = False):
    """d[key] as an array of ``shape`` (ints, None = any) and dtype kind ("f", "i", "b")."""
    a = d.get(key)
    if a is None and optional:
        return None
    if not isinstance(a, np.ndarray):
        raise SfmError(f"{where}: {key} is not an array")
    ok = {"f": np.issubdtype(a.dtype, np.number) and not np.issubdtype(a.dtype, np.bool_),
          "i": np.issubdtype(a.dtype, np.integer), "b": a.dtype == np.bool_}[kind]
    if not ok or a.ndim != len(shape) or any(s is not None and s != n
                                             for s, n in zip(shape, a.shape)):
        want = "×".join("N" if s is None else str(s) for s in shape)
        raise SfmError(f"{where}: {key} must be a {want} array of "
                       f"{ {'f': 'numbers', 'i': 'integers', 'b': 'booleans'}[kind] }")
    return a.astype(float) if kind == "f" else a


def _value(d: dict, key: str, types, where: str):
    """d[key] if it is of ``types`` (a bool only where ``types`` is bool)."""
    v = d.get(key)
    if not isinstance(v, types) or (isinstance(v, bool) and types is not bool):
        raise SfmError(f"{where}: {key} is missing or of the wrong type")
    return v


def _texts(d: dict, key: str, where: str) -> tuple[str, ...]:
    v = d.get(key, [])
    if not (isinstance(v, list) and all(isinstance(s, str) for s in v)):
        raise SfmError(f"{where}: {key} must be a list of texts")
    return tuple(v)


def _motion(d) -> RelativeMotion:
    w = "the reconstruction's motion"
    if not isinstance(d, dict):
        raise SfmError(f"{w} is missing")
    return RelativeMotion(_array(d, "R", (3, 3), "f", w), _array(d, "t", (3,), "f", w),
                          _value(d, "scale_known", bool, w), int(_value(d, "nullity", Integral, w)),
                          _value(d, "method", str, w), _array(d, "inliers", (None,), "b", w),
                          _texts(d, "warnings", w))


def _bundle(name: str, d, n_points: int) -> BundleResult:
    w = f"the {name} bundle adjustment"
    if not isinstance(d, dict):
        raise SfmError(f"{w}: a dict expected")
    R = _array(d, "R", (None, 3, 3), "f", w)
    it = int(_value(d, "iterations", Integral, w))
    rays = [_array(d, k, (None, 3), "f", w, optional=True) for k in _BUNDLE[5:]]
    return BundleResult(R, _array(d, "t", (len(R), 3), "f", w),
                        _array(d, "points", (n_points, 3), "f", w),
                        _array(d, "history", (it + 1,), "f", w), it,
                        float(_value(d, "rms", Real, w)), float(_value(d, "rms_start", Real, w)),
                        _array(d, "residuals", (None, 2), "f", w),
                        int(_value(d, "nfev", Integral, w)), _value(d, "method", str, w),
                        _value(d, "success", bool, w), _value(d, "message", str, w), *rays)


def _tracks(d) -> Tracks:
    w = "the reconstruction's tracks"
    if not isinstance(d, dict):
        raise SfmError(f"{w} are missing")
    view = _array(d, "view", (None,), "i", w)
    return Tracks(view, _array(d, "point", (len(view),), "i", w),
                  _array(d, "pixel", (len(view), 2), "f", w))


def reconstruction_from_dict(d) -> tuple[Reconstruction, Tracks]:
    """(Reconstruction, Tracks) of a tree of :func:`reconstruction_dict`; SfmError with
    the reason when it is malformed, inconsistent or of a newer version."""
    w = "the saved reconstruction"
    if not isinstance(d, dict) or not isinstance(d.get("version"), int):
        raise SfmError(f"{w} has no version")
    if d["version"] > VERSION:
        raise SfmError(f"{w} was saved by a newer Raycal (version {d['version']}; "
                       f"this one reads {VERSION})")
    tracks = _tracks(d.get("tracks"))
    R = _array(d, "R", (None, 3, 3), "f", w)
    V, P = len(R), len(np.unique(tracks.point))
    a = {k: _array(d, k, s, kind, w) for k, s, kind in (
        ("t", (V, 3), "f"), ("points", (P, 3), "f"), ("point_ids", (P,), "i"),
        ("n_obs", (P,), "i"), ("registered", (V,), "b"), ("linear_R", (V, 3, 3), "f"),
        ("linear_t", (V, 3), "f"), ("linear_points", (P, 3), "f"),
        ("used", (len(tracks.view),), "b"))}
    adjusted = _array(d, "adjusted", (P,), "b", w, optional=True)
    if not np.array_equal(a["point_ids"], np.unique(tracks.point)) or (
            len(tracks.view) and tracks.view.max() >= V):
        raise SfmError(f"{w}: its points or views do not match its tracks")
    bundles = d.get("bundles", {})
    if not isinstance(bundles, dict) or (bundles and adjusted is None):
        raise SfmError(f"{w}: bundles must be a dict, with the adjusted points")
    n_adj = 0 if adjusted is None else int(adjusted.sum())
    rec = Reconstruction(R, a["t"], a["points"], a["point_ids"], a["n_obs"], a["registered"],
                         a["linear_R"], a["linear_t"], a["linear_points"],
                         _motion(d.get("motion")), _value(d, "scale_known", bool, w), a["used"],
                         {str(k): _bundle(str(k), b, n_adj) for k, b in bundles.items()},
                         adjusted, _texts(d, "warnings", w))
    return rec, tracks
