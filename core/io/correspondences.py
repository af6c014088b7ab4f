"""The correspondences CSV: observations from any detector or structured-light setup.

Synopsis::

    ms = read_correspondences("matches.csv")       # MatchSet (CorrespondenceError if bad)
    write_correspondences("out.csv", ms)           # atomic; floats written exactly (repr)

Format: a header ``image,u,v,X,Y,Z`` and optionally ``point_id`` (any column order;
other columns are ignored), then one row per observation: ``image`` a free
identifier, ``(u, v)`` the pixel (origin at the centre of the top-left pixel),
``(X, Y, Z)`` the target point in target units. Without ``point_id`` the distinct
(X, Y, Z) are numbered 0, 1, … in order of first appearance.

Images keep the order in which they first appear, observations the order of their
rows. One target point may appear at several pixels of one image (a camera rig or
a mirror system calibrated as one generic camera): such rows are kept. Malformed
input raises :class:`CorrespondenceError` naming the file and line: missing
columns, wrong column count, non-numbers, NaN or infinite values, pixels beyond
``MAX_PIXEL_COORD`` (or outside the image when its size is given), coordinates beyond
``MAX_TARGET_EXTENT``, a point_id outside int64, a point_id with two different
coordinates, and exact duplicate rows.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from core.errors import RaycalError
from core.io.atomic import atomic_write_text
from core.limits import MAX_PIXEL_COORD, MAX_TARGET_EXTENT
from core.matches import REJECTED, ImageMatches, MatchSet

COLUMNS = ("image", "u", "v", "X", "Y", "Z")
_INT64 = (-2**63, 2**63 - 1)
HEADER = COLUMNS + ("point_id",)


class CorrespondenceError(RaycalError):
    """A malformed correspondences CSV (one line naming the file and line)."""


def _read_header(reader, name: str) -> tuple[list[str], dict[str, int]]:
    """The header's columns and the index of each known column; blank lines skipped.
    Raises CorrespondenceError for an empty file, duplicate or missing columns."""
    header = next(reader, None)
    while header is not None and not any(c.strip() for c in header):
        header = next(reader, None)
    if header is None:
        raise CorrespondenceError(f"{name}: file is empty (expected the header "
                                  f"{','.join(COLUMNS)}[,point_id])")
    cols = [c.strip() for c in header]
    hline = reader.line_num
    dup = sorted({c for c in cols if c and cols.count(c) > 1})
    if dup:
        raise CorrespondenceError(f"{name} line {hline}: column {dup[0]!r} appears twice")
    missing = [c for c in COLUMNS if c not in cols]
    if missing:
        raise CorrespondenceError(f"{name} line {hline}: missing column(s) {','.join(missing)} "
                                  f"(header must have {','.join(COLUMNS)}[,point_id])")
    return cols, {c: cols.index(c) for c in HEADER if c in cols}


def _numbers(row: list[str], at: dict[str, int], where: str) -> list[float]:
    """The finite numbers u, v, X, Y, Z of one row; where: "FILE line N" for errors."""
    vals = []
    for c in COLUMNS[1:]:
        s = row[at[c]].strip()
        try:
            v = float(s)
        except ValueError:
            raise CorrespondenceError(f"{where}: {c} = {s!r} is not a number") from None
        if not np.isfinite(v):
            raise CorrespondenceError(f"{where}: {c} = {s} is not finite")
        if c in ("u", "v") and abs(v) > MAX_PIXEL_COORD:
            raise CorrespondenceError(f"{where}: {c} = {s} is beyond any image "
                                      f"(|{c}| at most {MAX_PIXEL_COORD:g} px)")
        if c in ("X", "Y", "Z") and abs(v) > MAX_TARGET_EXTENT:
            raise CorrespondenceError(f"{where}: {c} = {s} is too large "
                                      f"(|{c}| at most {MAX_TARGET_EXTENT:g} target units)")
        vals.append(v)
    return vals


def read_correspondences(path, image_size=None) -> MatchSet:
    """Read a correspondences CSV into a MatchSet (target "", image_size as given).

    Every image gets detection ``ok`` with reason ``imported from FILE``; points are
    AUTO. image_size: ``(w, h)``; when given, a pixel outside the image rectangle
    ``[-1/2, w - 1/2] x [-1/2, h - 1/2]`` is refused. Raises CorrespondenceError (file and
    line named) on malformed input, including pixels beyond ``MAX_PIXEL_COORD``,
    coordinates beyond ``MAX_TARGET_EXTENT`` and a point_id outside int64
    (:mod:`core.limits`).
    """
    path = Path(path)
    name = path.name
    try:
        text = path.read_text("utf-8-sig")
    except FileNotFoundError:
        raise CorrespondenceError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise CorrespondenceError(f"{path}: cannot read ({e})") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    cols, at = _read_header(reader, name)
    has_id = "point_id" in at
    per_image: dict[str, list] = {}
    seen_rows: dict[tuple, int] = {}
    id_xyz: dict[int, tuple[tuple, int]] = {}
    xyz_id: dict[tuple, int] = {}
    for row in reader:
        line = reader.line_num
        if not any(c.strip() for c in row):
            continue
        if len(row) != len(cols):
            raise CorrespondenceError(f"{name} line {line}: expected {len(cols)} columns, "
                                      f"got {len(row)}")
        image = row[at["image"]].strip()
        if not image:
            raise CorrespondenceError(f"{name} line {line}: empty image identifier")
        u, v, X, Y, Z = _numbers(row, at, f"{name} line {line}")
        if image_size is not None and not (-0.5 <= u <= image_size[0] - 0.5
                                           and -0.5 <= v <= image_size[1] - 0.5):
            raise CorrespondenceError(f"{name} line {line}: pixel ({u:g}, {v:g}) is outside "
                                      f"the {image_size[0]}x{image_size[1]} image")
        xyz = (X, Y, Z)
        if has_id:
            s = row[at["point_id"]].strip()
            try:
                pid = int(s)
            except ValueError:
                raise CorrespondenceError(f"{name} line {line}: point_id = {s!r} is not an "
                                          f"integer") from None
            if not _INT64[0] <= pid <= _INT64[1]:
                raise CorrespondenceError(f"{name} line {line}: point_id = {s} is out of "
                                          "range (a 64-bit integer)")
            prev = id_xyz.get(pid)
            if prev is None:
                id_xyz[pid] = (xyz, line)
            elif prev[0] != xyz:
                raise CorrespondenceError(
                    f"{name} line {line}: point_id {pid} has coordinates {xyz} but "
                    f"{prev[0]} on line {prev[1]}")
        else:
            pid = xyz_id.setdefault(xyz, len(xyz_id))
        key = (image, u, v, X, Y, Z, pid)
        if key in seen_rows:
            raise CorrespondenceError(f"{name} line {line}: exact duplicate of line "
                                      f"{seen_rows[key]}")
        seen_rows[key] = line
        per_image.setdefault(image, []).append((u, v, X, Y, Z, pid))
    if not per_image:
        raise CorrespondenceError(f"{name}: no correspondences after the header")
    ms = MatchSet(target="", image_size=None if image_size is None else tuple(image_size))
    for image, rows in per_image.items():
        a = np.array([r[:5] for r in rows], float)
        ids = np.array([r[5] for r in rows], np.int64)
        ms.add_image(ImageMatches.new(image, a[:, :2], ids, a[:, 2:5], detection="ok",
                                      reason=f"imported from {name}"))
    return ms


def correspondences_text(ms: MatchSet, active_only: bool = True) -> str:
    """The CSV text of ``ms`` (header ``image,u,v,X,Y,Z,point_id``, floats in repr form).

    active_only: leave out rejected images and rejected points.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEADER)
    for im in ms.images.values():
        if active_only and im.status == REJECTED:
            continue
        keep = im.active_mask if active_only else np.ones(len(im), bool)
        for (u, v), (X, Y, Z), pid in zip(im.pixels[keep], im.points[keep], im.point_ids[keep]):
            w.writerow([im.image_id, repr(float(u)), repr(float(v)), repr(float(X)),
                        repr(float(Y)), repr(float(Z)), int(pid)])
    return buf.getvalue()


def write_correspondences(path, ms: MatchSet, active_only: bool = True) -> Path:
    """Write ``ms`` as a correspondences CSV atomically; returns the path.

    Reading the file back gives the same pixels, ids and coordinates bit for bit.
    """
    return atomic_write_text(path, correspondences_text(ms, active_only))
