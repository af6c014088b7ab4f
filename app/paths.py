"""Where the workbench keeps its own files: recent sessions and the crash-recovery copy.

The folder is ``$RAYCAL_HOME`` when set (tests point it at a temporary folder),
else the platform's application-data folder. Recovery: while a session has unsaved
changes, the window writes a copy to ``recovery/autosave.raycal`` with a note
``recovery/recovery.json`` saying which session it belongs to and when it was
written; a clean exit removes both, so finding them at start means a crash.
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


def recent_sessions() -> list[str]:
    f = home() / "recent.json"
    try:
        items = json.loads(f.read_text("utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return []
    return [p for p in items if isinstance(p, str) and Path(p).exists()][:MAX_RECENT]


def add_recent(path: str) -> list[str]:
    p = str(Path(path).resolve())
    items = [p] + [q for q in recent_sessions() if q != p]
    try:
        atomic_write_text(home() / "recent.json", json.dumps(items[:MAX_RECENT], indent=1))
    except WriteError:
        pass
    return items[:MAX_RECENT]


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
