"""Atomic file writes: write a temporary file beside the target, then ``os.replace``.

A crash or kill during a write leaves either the old file or the new one, never a
half-written file. Errors (missing folder, no permission, a path that is a folder)
raise :class:`WriteError` with a one-line reason, and no temporary file is left.
"""
from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

import numpy as np


class WriteError(OSError):
    """A file could not be written (one-line reason)."""


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise WriteError(f"cannot write {path}: it is a folder")
    if not folder.is_dir():
        raise WriteError(f"cannot write {path}: folder {folder} does not exist")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as e:
        raise WriteError(f"cannot write {path}: {e.strerror or e}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise WriteError(f"cannot write {path}: {e.strerror or e}") from None
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_save_npz(path, **arrays) -> Path:
    """``np.savez_compressed`` to ``path`` atomically (the name is used as given)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())
