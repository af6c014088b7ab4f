"""Pair files: the correspondences of an image pair as CSV ``u1,v1,u2,v2[,plane]``.

    pairs, planes = read_pairs("pair.csv")     # (N, 4) px, (N,) int (−1: no plane)
    write_pairs("out.csv", pairs, planes)      # atomic; header u1,v1,u2,v2,plane

Row k is one correspondence: pixel (u1, v1) of image 1 ↔ pixel (u2, v2) of image 2
(origin at the centre of the top-left pixel, v down). The optional ``plane`` column
labels coplanar pairs (the plane homography tools); −1 or an empty cell means none.
Other columns are ignored. Every failure is a :class:`PairFileError` with a one-line
reason (what ``raycal epipolar`` prints).
"""
from __future__ import annotations

import csv
import io
import os

import numpy as np

from core.errors import RaycalError
from core.io.atomic import atomic_write_bytes
from core.limits import MAX_PIXEL_COORD

COLUMNS = ("u1", "v1", "u2", "v2")


class PairFileError(RaycalError):
    """A pair file cannot be read or written (missing, bad header, bad number)."""


def read_pairs(path) -> tuple[np.ndarray, np.ndarray]:
    """Correspondences (N, 4) ``u1,v1,u2,v2`` px and plane labels (N,) int from a CSV.

    The header must name u1, v1, u2 and v2; a ``plane`` column is optional (−1 where
    absent or empty). Raises PairFileError.
    """
    if not os.path.isfile(path):
        raise PairFileError(f"no such file: {path}")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows, planes = _parse(csv.DictReader(fh), path)
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise PairFileError(f"cannot read {path}: {e}") from None
    pairs = np.array(rows, float).reshape(-1, 4)
    if not np.isfinite(pairs).all():
        raise PairFileError(f"{path}: pixels must be finite numbers")
    if (np.abs(pairs) > MAX_PIXEL_COORD).any():
        raise PairFileError(f"{path}: a pixel is beyond any image (|u|, |v| at most "
                            f"{MAX_PIXEL_COORD:g} px)")
    return pairs, np.array(planes, int)


def _parse(reader: csv.DictReader, path) -> tuple[list[list[float]], list[int]]:
    cols = [c.strip() for c in (reader.fieldnames or [])]
    missing = [c for c in COLUMNS if c not in cols]
    if missing:
        raise PairFileError(f"{path}: header must contain u1,v1,u2,v2 "
                            f"(missing {','.join(missing)})")
    rows, planes = [], []
    for line, row in enumerate(reader, start=2):
        row = {k.strip(): v for k, v in row.items() if k is not None}
        try:
            rows.append([float(row[c]) for c in COLUMNS])
        except (TypeError, ValueError):
            raise PairFileError(f"{path}: line {line}: u1,v1,u2,v2 must be numbers") from None
        cell = (row.get("plane") or "").strip()
        try:
            plane = int(float(cell)) if cell else -1
        except (ValueError, OverflowError):
            raise PairFileError(f"{path}: line {line}: plane must be an integer") from None
        if not -1 <= plane <= 2**31 - 1:
            raise PairFileError(f"{path}: line {line}: plane must be -1 (none) or a label "
                                f"0 … {2**31 - 1}, got {cell}")
        planes.append(plane)
    return rows, planes


def write_pairs(path, pairs: np.ndarray, planes: np.ndarray | None = None) -> None:
    """Write pairs (N, 4) px (4 decimals) and plane labels (N,) (None: all −1) atomically.

    Raises PairFileError when the file cannot be written.
    """
    pairs = np.asarray(pairs, float).reshape(-1, 4)
    planes = np.full(len(pairs), -1) if planes is None else np.asarray(planes, int).reshape(-1)
    if len(planes) != len(pairs):
        raise PairFileError(f"{len(pairs)} pairs but {len(planes)} plane labels")
    text = io.StringIO(newline="")
    writer = csv.writer(text)
    writer.writerow([*COLUMNS, "plane"])
    for row, plane in zip(pairs, planes):
        writer.writerow([f"{x:.4f}" for x in row] + [int(plane)])
    try:
        atomic_write_bytes(path, text.getvalue().encode("utf-8"))
    except OSError as e:
        raise PairFileError(str(e)) from None
