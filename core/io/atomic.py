"""Atomic file writes: write a temporary file beside the target, then ``os.replace``.

A crash or kill during a write leaves either the old file or the new one, never a
half-written file (a killed write may leave its hidden temporary ``.NAME.*.tmp``
beside the target; :func:`is_temporary` names them so that owners of a folder, such as
the session writer, can clean them). Errors (missing folder, no permission, a path that
is a folder) raise :class:`WriteError` with a one-line reason, and no temporary file is
left. A written file gets the mode an ordinary ``open(path, "w")`` would give it
(``0o666 & ~umask``), not ``mkstemp``'s private 0600.
"""
from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path

import numpy as np


class WriteError(OSError):
    """A file could not be written (one-line reason)."""


def current_umask() -> int:
    """The process umask (read from /proc where possible: setting it is not thread-safe)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode of a newly created regular file under the current umask."""
    return 0o666 & ~current_umask()


def is_temporary(name: str) -> bool:
    """True for the name of a temporary file :func:`atomic_write_bytes` creates."""
    return name.startswith(".") and name.endswith(".tmp")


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
        try:
            os.chmod(tmp, file_mode())
        except (OSError, NotImplementedError):  # a file system without modes: keep mkstemp's
            pass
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
