"""Sessions: a folder ``NAME.raycal/`` holding a versioned ``session.json`` and an array sidecar.

Synopsis::

    s = Session(matches=ms, calibrations={"generic-central": calib.to_dict()}, chosen=None)
    save_session("demo.raycal", s)          # atomic, under the session's lock
    save_session("demo.raycal", s, overwrite=False)   # SessionError if a session is there
    s2 = load_session("demo.raycal")        # SessionError with a one-line reason if bad
    update_session("demo.raycal", lambda s: s.calibrations.update(pinhole=d))  # read-modify-write

Layout: ``session.json`` = ``{"format": "raycal-session", "version": 1, "arrays":
"arrays-<token>.npz", "matches": …, "calibrations": …, "chosen": …, "settings": …}``.
Numpy arrays anywhere inside the JSON tree are stored in the sidecar and referenced
as ``{"__array__": "a17"}``. Saving writes the new sidecar under a fresh name first,
then replaces ``session.json`` atomically, then removes the old sidecars, so a crash
at any moment leaves a complete session (the old or the new one). Sessions of a
newer format version, or corrupt ones, are refused whole — never half-loaded: the
document's structure is checked (types of every field the loader reads), and every
failure is a :class:`SessionError` with a one-line reason.

Concurrency: every write happens under an exclusive advisory lock on ``.lock`` in the
session folder (``fcntl.flock`` on POSIX, ``msvcrt.locking`` on Windows; where neither
exists, no locking). A writer waits for the lock at most ``timeout`` seconds
(:data:`LOCK_TIMEOUT`), then fails with "session … is in use by process N". Commands
that add to a session use :func:`update_session`, which loads what is on disk *now*
under the lock, changes it and saves it, so concurrent additions are all kept. A
sidecar is removed only when ``session.json`` does not name it, and a reader that
finds its sidecar gone (a save replaced it meanwhile) reads the new ``session.json``.
Temporaries of killed writes are removed at the next save, or at the next load when
the lock is free.
"""
from __future__ import annotations

import json
import os
import re
import struct
import threading
import time
import uuid
import zipfile
import zlib
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.errors import RaycalError
from core.io.atomic import WriteError, atomic_save_npz, atomic_write_text, is_temporary
from core.matches import ImageMatches, MatchError, MatchSet

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None
try:  # Windows
    import msvcrt
except ImportError:
    msvcrt = None

FORMAT = "raycal-session"
VERSION = 1
SESSION_FILE = "session.json"
LOCK_FILE = ".lock"
LOCK_TIMEOUT = 30.0  # s a writer waits for a session another process is writing
STALE_TMP_S = 600.0  # age of a temporary counted as stale where no locking exists
_SIDECAR = re.compile(r"arrays-[A-Za-z0-9_-]{1,64}\.npz")


class SessionError(RaycalError):
    """A session cannot be read or written (one-line reason)."""


class SessionBusy(SessionError):
    """Another process holds the session's lock longer than the wait allowed."""


class SessionExists(SessionError):
    """``save_session(..., overwrite=False)`` onto an existing session."""


class _Corrupt(Exception):
    """Internal: the document is malformed (the reason); load_session adds the name."""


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
            if not isinstance(key, str) or key not in arrays:
                raise _Corrupt(f"array {str(key)[:40]!r} is missing from its array file")
            return arrays[key]
        return {k: _unpack(v, arrays) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unpack(v, arrays) for v in obj]
    return obj


# --- match set <-> plain tree -----------------------------------------------------------
_ENTRY_KEYS = ("image_id", "pixels", "point_ids", "points", "point_status", "status",
               "detection", "reason", "quality", "path", "relpath")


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


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _opt(v, types) -> bool:
    return v is None or isinstance(v, types)


def _array(e: dict, key: str, dtype, cols: int, where: str) -> np.ndarray:
    v = e.get(key)
    if not isinstance(v, (np.ndarray, list)):
        raise _Corrupt(f"{where}: {key} is not an array")
    try:
        a = np.asarray(v, dtype)
    except (TypeError, ValueError, OverflowError) as err:
        raise _Corrupt(f"{where}: {key} is not numeric ({str(err).splitlines()[0]})") from None
    if cols > 1 and a.size % cols:
        raise _Corrupt(f"{where}: {key} has {a.size} values, not rows of {cols}")
    return a.reshape(-1, cols) if cols > 1 else a.reshape(-1)


def _tree_to_matches(tree, folder: Path) -> MatchSet:
    if not isinstance(tree, dict):
        raise _Corrupt("matches is not an object")
    target = tree.get("target")
    if not _opt(target, str):
        raise _Corrupt("matches.target is not a string")
    size = tree.get("image_size")
    if size is not None and not (isinstance(size, list) and len(size) == 2
                                 and all(_is_int(x) and x > 0 for x in size)):
        raise _Corrupt("matches.image_size is not two positive integers")
    images = tree.get("images")
    if not isinstance(images, list):
        raise _Corrupt("matches.images is not a list")
    ms = MatchSet(target=target or "", image_size=tuple(size) if size else None)
    for k, e in enumerate(images):
        if not isinstance(e, dict):
            raise _Corrupt(f"matches.images[{k}] is not an object")
        iid = e.get("image_id")
        if not isinstance(iid, str):
            raise _Corrupt(f"matches.images[{k}].image_id is not a string")
        where = f"image {iid!r}"
        px = _array(e, "pixels", float, 2, where)
        ids = _array(e, "point_ids", np.int64, 1, where)
        X = _array(e, "points", float, 3, where)
        st = _array(e, "point_status", np.int8, 1, where)
        if not (len(px) == len(ids) == len(X) == len(st)):
            raise _Corrupt(f"{where}: pixels, point_ids, points and point_status differ "
                           "in length")
        if not _is_int(e.get("status")):
            raise _Corrupt(f"{where}: status is not an integer")
        for key in ("detection", "reason"):
            if not isinstance(e.get(key), str):
                raise _Corrupt(f"{where}: {key} is not a string")
        for key in ("path", "relpath"):
            if not _opt(e.get(key), str):
                raise _Corrupt(f"{where}: {key} is not a string")
        if not _opt(e.get("quality"), dict):
            raise _Corrupt(f"{where}: quality is not an object")
        extra = e.get("extra")
        if not _opt(extra, dict):
            raise _Corrupt(f"{where}: extra is not an object")
        extra = dict(extra or {})
        bad = [k for k in extra if k in _ENTRY_KEYS]
        if bad:
            raise _Corrupt(f"{where}: extra repeats {', '.join(bad)}")
        for key, dtype in (("point_flags", np.uint8), ("sigma_px", float)):
            if extra.get(key) is not None:
                extra[key] = _array(extra, key, dtype, 1, where)
                if len(extra[key]) != len(px):
                    raise _Corrupt(f"{where}: {key} differs in length from pixels")
        path = None
        try:
            if e.get("relpath"):
                cand = (folder / e["relpath"]).resolve()
                path = str(cand) if cand.exists() else e.get("path")
            elif e.get("path"):
                path = e["path"]
        except (OSError, ValueError, RuntimeError):  # a NUL byte, a symlink loop …
            path = e.get("path")
        im = ImageMatches(
            image_id=iid, pixels=px, point_ids=ids, points=X, point_status=st,
            status=int(e["status"]), detection=e["detection"], reason=e["reason"],
            path=path, quality=dict(e.get("quality") or {}))
        for key, v in extra.items():
            setattr(im, key, v)
        try:
            ms.add_image(im)
        except MatchError as err:
            raise _Corrupt(str(err)) from None
    return ms


# --- the lock ---------------------------------------------------------------------------------
_guard = threading.Lock()
_held: dict[str, list] = {}  # folder key → [RLock, fd or None, depth]
if hasattr(os, "register_at_fork"):  # a forked child holds none of its parent's locks
    os.register_at_fork(after_in_child=_held.clear)


def _try_lock(fd: int) -> bool:
    if fcntl is not None:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except OSError:  # BlockingIOError, EACCES, EAGAIN
            return False
    if msvcrt is not None:  # pragma: no cover - Windows
        try:
            os.lseek(fd, 0, os.SEEK_SET)
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
            return True
        except OSError:
            return False
    return True  # no locking on this platform


def _unlock(fd: int) -> None:
    try:
        os.ftruncate(fd, 0)
    except OSError:
        pass
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_UN)
        elif msvcrt is not None:  # pragma: no cover - Windows
            os.lseek(fd, 0, os.SEEK_SET)
            msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)
    finally:
        os.close(fd)


def lock_holder(folder) -> int | None:
    """The id of the process that holds (or last held) the session's lock, if known."""
    try:
        with open(Path(folder) / LOCK_FILE, "rb") as f:
            f.seek(1)  # byte 0 is the one locked on Windows
            return int(f.read(32).strip() or b"x")
    except (OSError, ValueError):
        return None


def _acquire_file(folder: Path, timeout: float) -> int:
    try:
        fd = os.open(folder / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as e:
        raise SessionError(f"cannot lock session {folder}: {e.strerror or e}") from None
    deadline = time.monotonic() + max(timeout, 0.0)
    while not _try_lock(fd):
        if time.monotonic() >= deadline:
            os.close(fd)
            pid = lock_holder(folder)
            who = f"process {pid}" if pid else "another process"
            raise SessionBusy(f"session {folder} is in use by {who}; try again when it has "
                              "finished")
        time.sleep(0.02)
    try:
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, f" {os.getpid()}\n".encode("ascii"))
    except OSError:
        pass
    return fd


@contextmanager
def session_lock(folder, timeout: float | None = None):
    """Hold the session folder's exclusive lock (re-entrant within a process).

    Waits at most ``timeout`` s (default :data:`LOCK_TIMEOUT`), then raises
    :class:`SessionBusy` naming the process that holds it.
    """
    folder = Path(folder)
    timeout = LOCK_TIMEOUT if timeout is None else timeout
    key = os.path.normcase(str(folder.resolve()))
    with _guard:
        entry = _held.setdefault(key, [threading.RLock(), None, 0])
    got = entry[0].acquire(timeout=timeout) if timeout > 0 else entry[0].acquire(blocking=False)
    if not got:
        raise SessionBusy(f"session {folder} is in use by another thread of this process")
    try:
        if entry[2] == 0:
            entry[1] = _acquire_file(folder, timeout)
        entry[2] += 1
        try:
            yield folder
        finally:
            entry[2] -= 1
            if entry[2] == 0:
                fd, entry[1] = entry[1], None
                _unlock(fd)
    finally:
        entry[0].release()


def _clean_temporaries(folder: Path, locked: bool) -> None:
    """Remove temporaries of killed session writes (every one of them, when the lock is
    held and real; only old ones where the platform has no locking)."""
    real = locked and (fcntl is not None or msvcrt is not None)
    try:
        names = [p for p in folder.iterdir()
                 if is_temporary(p.name) and (p.name.startswith(".arrays-")
                                              or p.name.startswith(f".{SESSION_FILE}."))]
    except OSError:
        return
    for p in names:
        try:
            if real or time.time() - p.stat().st_mtime > STALE_TMP_S:
                p.unlink()
        except OSError:
            pass


# --- public API -----------------------------------------------------------------------------
def session_folder(path) -> Path:
    """The session folder for a user-given path (``.raycal`` is appended when missing)."""
    p = Path(path)
    return p if p.suffix == ".raycal" else p.with_name(p.name + ".raycal")


def _existing_folder(path) -> Path:
    folder = Path(path)
    if folder.is_file() and folder.name == SESSION_FILE:
        folder = folder.parent
    return folder


def _write(folder: Path, session: Session) -> None:
    """Write ``session`` into ``folder`` (the caller holds the lock)."""
    arrays: dict[str, np.ndarray] = {}
    try:
        tree = {
            "format": FORMAT, "version": VERSION,
            "matches": _pack(_matches_to_tree(session.matches, folder), arrays),
            "calibrations": _pack(session.calibrations, arrays),
            "chosen": session.chosen,
            "settings": _pack(session.settings, arrays),
        }
    except (AttributeError, TypeError, ValueError) as e:
        raise SessionError(f"cannot save session: state is not serialisable ({e})") from None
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
        try:
            (folder / sidecar).unlink()
        except OSError:
            pass
        raise SessionError(str(e)) from None
    _remove_unreferenced(folder)
    _clean_temporaries(folder, locked=True)


def _remove_unreferenced(folder: Path) -> None:
    """Remove the sidecars ``session.json`` does not name (the caller holds the lock)."""
    try:
        keep = json.loads((folder / SESSION_FILE).read_text("utf-8")).get("arrays")
    except (OSError, ValueError, AttributeError):
        return  # cannot tell which one is in use: remove none
    for old in folder.glob("arrays-*.npz"):
        if old.name != keep:
            try:
                old.unlink()
            except OSError:  # in use (Windows): removed by a later save
                pass


def save_session(path, session: Session, *, overwrite: bool = True,
                 timeout: float | None = None) -> Path:
    """Write ``session`` to the folder ``path`` (created if needed) atomically; returns it.

    Holds the session's lock while writing (waiting at most ``timeout`` s). With
    ``overwrite=False`` an existing session there is refused (:class:`SessionExists`),
    checked under the lock so that two writers cannot both create it.
    """
    folder = session_folder(path)
    if folder.exists() and not folder.is_dir():
        raise SessionError(f"cannot save session: {folder} exists and is not a folder")
    try:
        folder.mkdir(parents=False, exist_ok=True)
    except OSError as e:
        raise SessionError(f"cannot create session folder {folder}: {e.strerror or e}") from None
    with session_lock(folder, timeout):
        if not overwrite and (folder / SESSION_FILE).exists():
            n = _count_calibrations(folder)
            what = f" with {n} calibration{'s' * (n != 1)}" if n else ""
            raise SessionExists(f"session {folder} exists{what}; pass --force to replace it")
        _write(folder, session)
    return folder


def _count_calibrations(folder: Path) -> int:
    try:
        cals = json.loads((folder / SESSION_FILE).read_text("utf-8")).get("calibrations")
        return len(cals) if isinstance(cals, dict) else 0
    except (OSError, ValueError, AttributeError, RecursionError):
        return 0


def update_session(path, change, *, timeout: float | None = None):
    """Read-modify-write under the lock: load the session as it is on disk now, call
    ``change(session)`` and save the result; returns what ``change`` returned. If
    ``change`` raises, nothing is written."""
    folder = _existing_folder(path)
    if not (folder / SESSION_FILE).is_file():
        raise SessionError(f"{folder} is not a Raycal session (no {SESSION_FILE})")
    with session_lock(folder, timeout):
        session = _load(folder)
        result = change(session)
        _write(folder, session)
    return result


def load_session(path) -> Session:
    """Read a session folder; raises SessionError (one line) for missing, corrupt or newer ones."""
    folder = _existing_folder(path)
    f = folder / SESSION_FILE
    if not f.is_file():
        raise SessionError(f"{folder} is not a Raycal session (no {SESSION_FILE})")
    _clean_after_kill(folder)
    return _load(folder)


def _clean_after_kill(folder: Path) -> None:
    """At open: remove temporaries of killed writes if no live writer holds the lock."""
    try:
        if not any(is_temporary(p.name) for p in folder.iterdir()):
            return
        with session_lock(folder, timeout=0):
            _clean_temporaries(folder, locked=True)
    except (SessionError, OSError):
        pass  # busy or read-only: a later save cleans them


def _read_tree(folder: Path):
    f = folder / SESSION_FILE
    try:
        raw = f.read_bytes()
        tree = json.loads(raw.decode("utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        why = "nested too deeply" if isinstance(e, RecursionError) else str(e).splitlines()[0]
        raise SessionError(f"session file {f} is corrupt: {why}") from None
    if not isinstance(tree, dict) or tree.get("format") != FORMAT:
        raise SessionError(f"{f} is not a Raycal session file")
    version = tree.get("version")
    if not _is_int(version) or version < 1:
        raise SessionError(f"session file {f} is corrupt: no valid format version")
    if version > VERSION:
        raise SessionError(f"session {folder.name} was written by a newer Raycal "
                           f"(format {version}, this version reads up to {VERSION}); upgrade Raycal")
    return raw, tree


# What numpy's and zipfile's readers raise for a damaged archive (an encrypted or
# "newer version" member raises RuntimeError / NotImplementedError, a header that
# claims a huge array MemoryError).
_SIDECAR_ERRORS = (OSError, ValueError, EOFError, KeyError, TypeError, IndexError,
                   NotImplementedError, RuntimeError, MemoryError, zipfile.BadZipFile,
                   zlib.error, struct.error)


def _why(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


#: (key, arrays) of the sidecar read last, kept for one more read: a read-modify-write
#: (:func:`update_session`) right after a load reads the same sidecar again. A sidecar
#: is written once under a fresh name and never rewritten; the key holds its path,
#: inode, size and mtime too. Only sidecars up to CACHE_BYTES are kept (a copy in memory).
_last_read: tuple | None = None
CACHE_BYTES = 16 << 20


def _read_arrays(folder: Path, name) -> dict:
    """The arrays of sidecar ``name`` in ``folder`` (read from the file, or the copy kept
    at the previous read of the same file)."""
    global _last_read
    if not isinstance(name, str) or not _SIDECAR.fullmatch(name):
        raise _Corrupt("its array sidecar name is not valid")
    path = folder / name
    try:
        st = path.stat()
        key = (os.path.abspath(path), st.st_ino, st.st_size, st.st_mtime_ns)
    except OSError:
        key = None
    last, _last_read = _last_read, None
    if key is not None and last is not None and last[0] == key:
        return last[1]
    arrays = _read_npz(folder, name)
    if key is not None and st.st_size <= CACHE_BYTES:
        _last_read = (key, {k: v.copy() for k, v in arrays.items()})
    return arrays


def _read_npz(folder: Path, name: str) -> dict:
    try:
        z = np.load(folder / name, allow_pickle=False)
    except FileNotFoundError:
        raise _Corrupt(f"its array file {name} is missing") from None
    except _SIDECAR_ERRORS as e:
        raise _Corrupt(f"cannot read its arrays ({_why(e)})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise _Corrupt(f"its array file {name} is not an NPZ archive")
    try:
        with z:
            return {k: z[k] for k in z.files}
    except _SIDECAR_ERRORS as e:
        raise _Corrupt(f"cannot read its arrays ({_why(e)})") from None


def _load(folder: Path) -> Session:
    last = None
    for _ in range(5):  # a save may replace the sidecar between the two reads
        raw, tree = _read_tree(folder)
        try:
            arrays = _read_arrays(folder, tree.get("arrays"))
            break
        except _Corrupt as e:
            last = e
            try:
                again = (folder / SESSION_FILE).read_bytes()
            except OSError:
                again = raw
            if again == raw:
                raise SessionError(f"session {folder.name} is corrupt: {e}") from None
    else:
        raise SessionError(f"session {folder.name} is corrupt: {last}")
    try:
        cals = tree.get("calibrations")
        if not _opt(cals, dict) or not all(isinstance(v, dict) for v in (cals or {}).values()):
            raise _Corrupt("calibrations is not an object of objects")
        chosen = tree.get("chosen")
        if not _opt(chosen, str):
            raise _Corrupt("chosen is not a string")
        settings = tree.get("settings")
        if not _opt(settings, dict):
            raise _Corrupt("settings is not an object")
        if "matches" not in tree:
            raise _Corrupt("it has no matches")
        matches = _tree_to_matches(_unpack(tree["matches"], arrays), folder)
        return Session(matches=matches, calibrations=_unpack(cals or {}, arrays),
                       chosen=chosen, settings=_unpack(settings or {}, arrays))
    except _Corrupt as e:
        raise SessionError(f"session {folder.name} is corrupt: {e}") from None
    except SessionError:
        raise
    except RecursionError:
        raise SessionError(f"session {folder.name} is corrupt: nested too deeply") from None
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as e:
        raise SessionError(f"session {folder.name} is corrupt: {type(e).__name__} "
                           f"{str(e).splitlines()[0] if str(e) else ''}".rstrip()) from None
