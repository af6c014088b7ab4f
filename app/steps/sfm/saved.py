"""The "Structure from motion" step as saved in a session's GUI state, read back with checks.

    {"version": 2, "pair": [a, b], "ba": "ray-point", "threshold_px": 2.0,
     "views": [{"name": …, "source": …, "path": image file | null,
                "image": (H, W) uint8 array when path is null, "model": model dict | null}, …],
     "matches": [{"views": [a, b], "pixels_a": (N, 2), "pixels_b": (N, 2),
                  "status": (N,) int8, "residual": (N,)}, …],
     "subsets": {"A": "0-20, 25", "B": ""},
     "result": reconstruction tree (:mod:`core.sfm.saved`) | absent, "stale": bool}

Arrays stay numpy arrays: the session stores them in its array sidecar (written before
``session.json`` is replaced atomically, :mod:`core.io.session`). The last reconstruction
is saved with its tracks ("stale": the matches changed since), so it is shown again when
the session opens; version 1 (no result) still reads. A malformed entry (a newer or
unknown version, an image that no longer reads, a damaged model, match array or
reconstruction) is refused as a whole rather than half-loaded: :func:`read_step` returns
None and the reason.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from numbers import Real

import numpy as np

from core.errors import RaycalError
from core.sfm.match_edits import STATUS_NAMES, PairMatches

VERSION = 2
READS = (1, 2)              # versions read: 1 had no reconstruction


@dataclass(frozen=True)
class SavedStep:
    """views: (image (H, W) uint8, model or None, name, source, path or None) per view;
    pairs: PairMatches by (a, b); the shown pair; BA mode; threshold (px); subset texts;
    result: (Reconstruction, Tracks) or None; stale: the matches changed since it."""

    views: list
    pairs: dict
    pair: tuple[int, int]
    ba: str
    threshold_px: float
    subsets: dict = field(default_factory=dict)
    result: tuple | None = None
    stale: bool = False


class Malformed(ValueError):
    """A saved entry that does not read back (the reason)."""


def step_dict(views, pairs: dict, pair, ba: str, threshold_px: float, subsets: dict,
              result=None, stale: bool = False) -> dict:
    """The step as a GUI-state dict (module docstring). views: objects with image, model,
    name, source and path; pairs: PairMatches by (a, b); subsets: name → text; result:
    (Reconstruction, Tracks) or None; stale: the matches changed since the result."""
    from core.sfm.saved import reconstruction_dict
    extra = {} if result is None else {"result": reconstruction_dict(*result),
                                       "stale": bool(stale)}
    return {"version": VERSION, **extra, "pair": [int(pair[0]), int(pair[1])], "ba": ba,
            "threshold_px": float(threshold_px),
            "views": [{"name": v.name, "source": v.source, "path": v.path,
                       **({} if v.path else {"image": np.asarray(v.image, np.uint8)}),
                       "model": None if v.model is None else v.model.to_dict()} for v in views],
            "matches": [{"views": list(m.views), "pixels_a": m.pixels_a, "pixels_b": m.pixels_b,
                         "status": m.status, "residual": m.residual} for m in pairs.values()],
            "subsets": {k: str(t) for k, t in subsets.items()}}


def _image(d: dict, k: int) -> np.ndarray:
    path = d.get("path")
    if path is not None:
        import cv2
        if not isinstance(path, str) or (img := cv2.imread(path, cv2.IMREAD_GRAYSCALE)) is None:
            raise Malformed(f"view {k}: image {path} cannot be read")
        return img
    img = d.get("image")
    if not (isinstance(img, np.ndarray) and img.ndim == 2 and img.dtype == np.uint8):
        raise Malformed(f"view {k}: no image file and no (H, W) uint8 image")
    return img


def _view(d, k: int) -> tuple:
    if not (isinstance(d, dict) and isinstance(d.get("name"), str)
            and isinstance(d.get("source"), str)):
        raise Malformed(f"view {k}: expected a dict with a name and a source")
    img, model = _image(d, k), d.get("model")
    if model is not None:
        from core.models import model_from_dict
        try:
            model = model_from_dict(model)
        except (RaycalError, KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
            raise Malformed(f"view {k}: its camera cannot be read ({e})") from None
        if tuple(model.image_size) != img.shape[1::-1]:
            raise Malformed(f"view {k}: the camera's size {tuple(model.image_size)} is not the "
                            f"image's {img.shape[1::-1]}")
    return img, model, d["name"], d["source"], d.get("path")


def _matches(d, n_views: int) -> PairMatches:
    if not isinstance(d, dict):
        raise Malformed("matches: expected a dict per pair")
    views = d.get("views")
    if not (isinstance(views, list) and len(views) == 2 and all(isinstance(v, int) for v in views)
            and 0 <= views[0] < views[1] < n_views):
        raise Malformed(f"matches: views must be two view numbers a < b below {n_views}")
    arrays = [d.get(k) for k in ("pixels_a", "pixels_b", "status", "residual")]
    if not all(isinstance(a, np.ndarray) and np.issubdtype(a.dtype, np.number) for a in arrays):
        raise Malformed(f"matches of views {views}: numeric arrays expected")
    a, b, status, residual = arrays
    n = len(a)
    if a.shape != (n, 2) or b.shape != (n, 2) or status.shape != (n,) or residual.shape != (n,):
        raise Malformed(f"matches of views {views}: pixels (N, 2) and status, residual (N,)")
    if not (np.isfinite(a).all() and np.isfinite(b).all() and np.isin(status, list(STATUS_NAMES)).all()):
        raise Malformed(f"matches of views {views}: non-finite pixels or an unknown status")
    return PairMatches.from_pixels(tuple(views), a, b, status, residual)


def _options(d: dict, n_views: int, ba_choices) -> tuple:
    pair, ba, th = d.get("pair", [0, 1]), d.get("ba", "ray-point"), d.get("threshold_px", 2.0)
    if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(v, int) for v in pair)):
        raise Malformed("pair: two view numbers expected")
    if ba not in ba_choices:
        raise Malformed(f"ba: {ba!r} is not one of {', '.join(ba_choices)}")
    if not (isinstance(th, Real) and not isinstance(th, bool) and np.isfinite(th) and th > 0):
        raise Malformed("threshold_px: a positive number expected")
    pair = tuple(pair) if 0 <= pair[0] < pair[1] < max(n_views, 2) else (0, 1)
    subsets = d.get("subsets", {})
    if not (isinstance(subsets, dict) and all(isinstance(t, str) for t in subsets.values())):
        raise Malformed("subsets: texts by name expected")
    return pair, ba, float(th), dict(subsets)


def read_step(d, ba_choices) -> tuple[SavedStep | None, str]:
    """(the saved step of a GUI-state dict, "") or (None, the reason) when it is malformed;
    ba_choices: the BA modes the step offers."""
    try:
        version = d.get("version") if isinstance(d, dict) else d
        if version not in READS:
            newer = isinstance(version, int) and not isinstance(version, bool) and version > VERSION
            raise Malformed(f"unknown version {version!r}"
                            + (": saved by a newer Raycal" if newer else ""))
        rows, matches = d.get("views", []), d.get("matches", [])
        if not (isinstance(rows, list) and isinstance(matches, list)):
            raise Malformed("views and matches must be lists")
        views = [_view(v, k) for k, v in enumerate(rows)]
        pairs = {m.views: m for m in (_matches(x, len(views)) for x in matches)}
        pair, ba, th, subsets = _options(d, len(views), ba_choices)
        result, stale = _result(d, views)
    except Malformed as e:
        return None, str(e)
    return SavedStep(views, pairs, pair, ba, th, subsets, result, stale), ""


def _result(d: dict, views) -> tuple:
    """(Reconstruction, Tracks) or None, and the stale flag; Malformed when the saved
    reconstruction does not read or does not fit the views."""
    if "result" not in d:
        return None, False
    from core.sfm.errors import SfmError
    from core.sfm.saved import reconstruction_from_dict
    try:
        rec, tracks = reconstruction_from_dict(d["result"])
    except SfmError as e:
        raise Malformed(str(e)) from None
    if len(rec.R) != len(views):
        raise Malformed(f"the saved reconstruction has {len(rec.R)} views, the step {len(views)}")
    stale = d.get("stale", False)
    if not isinstance(stale, bool):
        raise Malformed("stale: true or false expected")
    return (rec, tracks), stale
