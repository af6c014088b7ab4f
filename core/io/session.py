"""Sessions: a folder ``NAME.raycal/`` holding a versioned ``session.json`` and an array sidecar.

Synopsis::

    s = Session(matches=ms, calibrations={"generic-central": calib.to_dict()}, chosen=None)
    save_session("demo.raycal", s)          # atomic
    s2 = load_session("demo.raycal")        # SessionError with a one-line reason if bad

Layout: ``session.json`` = ``{"format": "raycal-session", "version": 1, "arrays":
"arrays-<token>.npz", "matches": …, "calibrations": …, "chosen": …, "settings": …}``.
Numpy arrays anywhere inside the JSON tree are stored in the sidecar and referenced
as ``{"__array__": "a17"}``. Saving writes the new sidecar under a fresh name first,
then replaces ``session.json`` atomically, then removes the old sidecars, so a crash
at any moment leaves a complete session (the old or the new one). Sessions of a
newer format version, or corrupt ones, are refused whole — never half-loaded.
"""
from __future__ import annotations

import json
import os
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.errors import RaycalError
from core.io.atomic import WriteError, atomic_save_npz, atomic_write_text
from core.matches import ImageMatches, MatchSet

FORMAT = "raycal-session"
VERSION = 1
SESSION_FILE = "session.json"


class SessionError(RaycalError):
    """A session cannot be read or written (one-line reason)."""


@dataclass
class Session:
    """What a session holds.

    matches: the match set; calibrations: model name → ``Calibration.to_dict()``
    (JSON-able, numpy arrays allowed); chosen: the name of the model the user kept;
    settings: free-form JSON-able state (target spec, detection options, GUI state).
    """

    matches: MatchSet = field(default_factory=MatchSet)
    calibrations: dict = field(default_factory=dict)
    chosen: str | None = None
    settings: dict = field(default_factory=dict)


# --- array-aware JSON ---------------------------------------------------------------
def _pack(obj, arrays: dict):
    if isinstance(obj, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = obj
        return {"__array__": key}
    if isinstance(obj, dict):
        return {str(k): _pack(v, arrays) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_pack(v, arrays) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _unpack(obj, arrays):
    if isinstance(obj, dict):
        if set(obj) == {"__array__"}:
            key = obj["__array__"]
            if key not in arrays:
                raise SessionError(f"session is corrupt: array {key} missing from the sidecar")
            return arrays[key]
        return {k: _unpack(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unpack(v, arrays) for v in obj]
    return obj


# --- match set <-> plain tree -----------------------------------------------------------
def _matches_to_tree(ms: MatchSet, folder: Path) -> dict:
    images = []
    for im in ms.images.values():
        entry = {
            "image_id": im.image_id, "pixels": im.pixels, "point_ids": im.point_ids,
            "points": im.points, "point_status": im.point_status, "status": int(im.status),
            "detection": im.detection, "reason": im.reason, "quality": im.quality,
            "path": None, "relpath": None,
        }
        if im.path:
            p = Path(im.path).resolve()
            entry["path"] = str(p)
            entry["relpath"] = os.path.relpath(p, folder.resolve())
        extra = {k: v for k, v in vars(im).items() if k not in entry}
        if extra:
            entry["extra"] = extra
        images.append(entry)
    return {"target": ms.target,
            "image_size": list(ms.image_size) if ms.image_size else None,
            "images": images}


def _tree_to_matches(tree: dict, folder: Path) -> MatchSet:
    ms = MatchSet(target=tree.get("target", ""),
                  image_size=tuple(tree["image_size"]) if tree.get("image_size") else None)
    for e in tree["images"]:
        path = None
        if e.get("relpath"):
            cand = (folder / e["relpath"]).resolve()
            path = str(cand) if cand.exists() else e.get("path")
        elif e.get("path"):
            path = e["path"]
        im = ImageMatches(
            image_id=e["image_id"], pixels=np.asarray(e["pixels"], float).reshape(-1, 2),
            point_ids=np.asarray(e["point_ids"], np.int64).reshape(-1),
            points=np.asarray(e["points"], float).reshape(-1, 3),
            point_status=np.asarray(e["point_status"], np.int8).reshape(-1),
            status=int(e["status"]), detection=e["detection"], reason=e["reason"],
            path=path, quality=dict(e.get("quality") or {}))
        for k, v in (e.get("extra") or {}).items():
            setattr(im, k, v)
        ms.add_image(im)
    return ms


# --- public API -----------------------------------------------------------------------------
def session_folder(path) -> Path:
    """The session folder for a user-given path (``.raycal`` is appended when missing)."""
    p = Path(path)
    return p if p.suffix == ".raycal" else p.with_name(p.name + ".raycal")


def save_session(path, session: Session) -> Path:
    """Write ``session`` to the folder ``path`` (created if needed) atomically; returns it."""
    folder = session_folder(path)
    if folder.exists() and not folder.is_dir():
        raise SessionError(f"cannot save session: {folder} exists and is not a folder")
    try:
        folder.mkdir(parents=False, exist_ok=True)
    except OSError as e:
        raise SessionError(f"cannot create session folder {folder}: {e.strerror or e}") from None
    arrays: dict[str, np.ndarray] = {}
    tree = {
        "format": FORMAT, "version": VERSION,
        "matches": _pack(_matches_to_tree(session.matches, folder), arrays),
        "calibrations": _pack(session.calibrations, arrays),
        "chosen": session.chosen,
        "settings": _pack(session.settings, arrays),
    }
    sidecar = f"arrays-{uuid.uuid4().hex[:12]}.npz"
    tree["arrays"] = sidecar
    try:
        text = json.dumps(tree, indent=1, allow_nan=True)
    except (TypeError, ValueError) as e:
        raise SessionError(f"cannot save session: state is not serialisable ({e})") from None
    try:
        atomic_save_npz(folder / sidecar, **arrays)
        atomic_write_text(folder / SESSION_FILE, text)
    except WriteError as e:
        raise SessionError(str(e)) from None
    for old in folder.glob("arrays-*.npz"):
        if old.name != sidecar:
            try:
                old.unlink()
            except OSError:
                pass
    return folder


def load_session(path) -> Session:
    """Read a session folder; raises SessionError (one line) for missing, corrupt or newer ones."""
    folder = Path(path)
    if folder.is_file() and folder.name == SESSION_FILE:
        folder = folder.parent
    f = folder / SESSION_FILE
    if not f.is_file():
        raise SessionError(f"{folder} is not a Raycal session (no {SESSION_FILE})")
    try:
        tree = json.loads(f.read_text("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SessionError(f"session file {f} is corrupt: {e}") from None
    if not isinstance(tree, dict) or tree.get("format") != FORMAT:
        raise SessionError(f"{f} is not a Raycal session file")
    version = tree.get("version")
    if not isinstance(version, int):
        raise SessionError(f"session file {f} is corrupt: no format version")
    if version > VERSION:
        raise SessionError(f"session {folder.name} was written by a newer Raycal "
                           f"(format {version}, this version reads up to {VERSION}); upgrade Raycal")
    try:
        with np.load(folder / tree["arrays"], allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, KeyError, ValueError, TypeError) as e:
        raise SessionError(f"session {folder.name} is corrupt: cannot read its arrays ({e})") from None
    try:
        matches = _tree_to_matches(_unpack(tree["matches"], arrays), folder)
        return Session(matches=matches,
                       calibrations=_unpack(tree.get("calibrations") or {}, arrays),
                       chosen=tree.get("chosen"),
                       settings=_unpack(tree.get("settings") or {}, arrays))
    except SessionError:
        raise
    except (KeyError, TypeError, ValueError) as e:
        raise SessionError(f"session {folder.name} is corrupt: {type(e).__name__} {e}") from None
