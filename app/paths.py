"""Where the workbench keeps its own files: recent sessions and the crash-recovery copy.

The folder is ``$RAYCAL_HOME`` when set (tests point it at a temporary folder),
else the platform's application-data folder (``QStandardPaths``). Recent sessions:
``recent.json``, a list of session folder paths, newest first. Recovery: while a
session has unsaved changes, the window writes a copy to ``recovery/autosave.raycal``
with a note ``recovery/recovery.json`` saying which session it belongs to and when it
was written; a clean exit removes both, so finding them at start means a crash.
"""
from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

from core.io.atomic import WriteError, atomic_write_text

MAX_RECENT = 8


def home() -> Path:
    env = os.environ.get("RAYCAL_HOME")
    if env:
        p = Path(env)
    else:
        from PySide6.QtCore import QStandardPaths

        p = Path(QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation)) / "raycal"
    p.mkdir(parents=True, exist_ok=True)
    return p


def _write_recent(items: list[str]) -> None:
    try:
        atomic_write_text(home() / "recent.json", json.dumps(items[:MAX_RECENT], indent=1))
    except WriteError:
        pass


def recent_sessions(notes: list[str] | None = None) -> list[str]:
    """The recent sessions, newest first, that are still session folders on disk.

    Entries that are gone, are not sessions or are not paths at all are dropped from
    the list (for good), each with a one-line reason appended to ``notes``; so is an
    unreadable list as a whole.
    """
    f = home() / "recent.json"
    dropped: list[str] = []
    try:
        items = json.loads(f.read_text("utf-8")) if f.exists() else []
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        items = None
    if not isinstance(items, list):
        items = []
        dropped.append(f"the list of recent sessions ({f}) was unreadable: it starts anew")
    keep = []
    for p in items:
        if not isinstance(p, str) or not p:
            dropped.append(f"dropped a corrupt entry of the recent sessions: {p!r}")
        elif not Path(p).exists():
            dropped.append(f"dropped a recent session that no longer exists: {p}")
        elif not (Path(p) / "session.json").is_file():
            dropped.append(f"dropped a recent entry that is not a session: {p}")
        elif p not in keep:
            keep.append(p)
    if dropped:
        _write_recent(keep)
    if notes is not None:
        notes.extend(dropped)
    return keep[:MAX_RECENT]


def add_recent(path: str) -> list[str]:
    p = str(Path(path).resolve())
    items = [p] + [q for q in recent_sessions() if q != p]
    _write_recent(items)
    return items[:MAX_RECENT]


def remove_recent(path: str) -> list[str]:
    """Drop ``path`` from the recent sessions; returns the list left."""
    items = [q for q in recent_sessions() if q != path]
    _write_recent(items)
    return items


def recovery_folder() -> Path:
    d = home() / "recovery"
    d.mkdir(exist_ok=True)
    return d


def recovery_session() -> Path:
    return recovery_folder() / "autosave.raycal"


def write_recovery_note(session_path: str | None, title: str) -> None:
    atomic_write_text(recovery_folder() / "recovery.json", json.dumps(
        {"session": session_path, "title": title, "time": time.time(), "pid": os.getpid()}))


def recovery_note() -> dict | None:
    """The note of a recovery copy left by a crashed run, or None."""
    f = recovery_folder() / "recovery.json"
    if not f.is_file() or not (recovery_session() / "session.json").is_file():
        return None
    try:
        note = json.loads(f.read_text("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return note if isinstance(note, dict) else None


def clear_recovery() -> None:
    d = recovery_folder()
    (d / "recovery.json").unlink(missing_ok=True)
    shutil.rmtree(recovery_session(), ignore_errors=True)
