"""Helpers shared by the sub-commands: a terminal progress bar, session and report I/O."""
from __future__ import annotations

import json
import math
import sys
import time

import numpy as np

from app.cli import UserError


class ProgressBar:
    """``progress(done, total, message)`` callback drawing one line on stderr.

    On a terminal the line is redrawn in place; otherwise (CI, pipes) a line is
    printed at most every 10 % so logs stay short.
    """

    def __init__(self, label: str, stream=None, width: int = 30):
        self.label, self.stream, self.width = label, stream or sys.stderr, width
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.last_decile = -1
        self.t0 = time.perf_counter()

    def __call__(self, done: int, total: int, message: str = "") -> None:
        frac = done / total if total else 1.0
        if self.tty:
            n = int(round(frac * self.width))
            bar = "#" * n + "-" * (self.width - n)
            self.stream.write(f"\r{self.label} [{bar}] {done}/{total} {message[:40]:<40}")
            if done >= total:
                self.stream.write("\n")
            self.stream.flush()
        else:
            decile = int(frac * 10)
            if decile != self.last_decile or done >= total:
                self.last_decile = decile
                self.stream.write(f"{self.label}: {done}/{total} {message}\n")

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0


def open_session(path):
    """Load a session or raise UserError with the loader's one-line reason."""
    from core.io.session import SessionError, load_session

    try:
        return load_session(path)
    except SessionError as e:
        raise UserError(str(e)) from None


def refuse_existing(path, force: bool) -> None:
    """Before the work: an existing session at ``path`` is kept unless ``--force`` (the
    save checks again under the session's lock)."""
    from core.io.session import SESSION_FILE, session_folder

    folder = session_folder(path)
    if not force and (folder / SESSION_FILE).exists():
        raise UserError(f"session {folder} exists; pass --force to replace it "
                        "(its matches and calibrations are lost)")


def check_report_path(path) -> None:
    """Before the work: ``--report PATH`` must be a file in an existing, writable folder."""
    import os
    from pathlib import Path

    if path is None:
        return
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise UserError(f"--report {path}: it is a folder")
    if not folder.is_dir():
        raise UserError(f"--report {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise UserError(f"--report {path}: not writable")


def update_session_or_fail(path, change):
    """Read-modify-write of the session under its lock (UserError on failure)."""
    from core.io.session import SessionError, update_session

    try:
        return update_session(path, change)
    except SessionError as e:
        raise UserError(str(e)) from None


def save_session_or_fail(path, session):
    from core.io.session import SessionError, save_session

    try:
        return save_session(path, session)
    except SessionError as e:
        raise UserError(str(e)) from None


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return _jsonable(o.tolist())
    if isinstance(o, np.generic):
        o = o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def write_report(path, report: dict) -> None:
    """Write a report as JSON atomically (NaN/inf become null); UserError on failure."""
    from core.io.atomic import WriteError, atomic_write_text

    try:
        atomic_write_text(path, json.dumps(_jsonable(report), indent=2) + "\n")
    except WriteError as e:
        raise UserError(str(e)) from None


def format_table(rows: list[dict], columns: list[tuple[str, str, str]]) -> str:
    """Markdown table; columns are (key, header, format spec)."""
    head = "| " + " | ".join(h for _, h, _ in columns) + " |"
    sep = "|" + "|".join("---" for _ in columns) + "|"
    lines = [head, sep]
    for r in rows:
        cells = []
        for key, _, fmt in columns:
            v = r.get(key)
            if v is None or (isinstance(v, float) and not math.isfinite(v)):
                cells.append("–")
            else:
                cells.append(format(v, fmt))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def parse_size(text: str, what: str = "--size") -> tuple[int, int]:
    """``--size WIDTHxHEIGHT`` → (w, h) px, both positive and within the image limits
    of :mod:`core.limits`; UserError otherwise."""
    from core.limits import LimitError, check_image_size

    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise UserError(f"{what} must be WIDTHxHEIGHT, e.g. 1280x720, got {text!r}") from None
    if w <= 0 or h <= 0:
        raise UserError(f"{what} must be positive, got {text!r}")
    try:
        return check_image_size((w, h), what)
    except LimitError as e:
        raise UserError(str(e)) from None
