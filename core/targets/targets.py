"""Calibration targets: what points a target has, and where they are on it.

Synopsis::

    t = parse_target("chessboard:9x6:25mm")      # 9x6 inner corners, 25 mm squares
    t.ids, t.points                               # (54,) int64, (54, 3) float64 (mm, Z = 0)
    parse_target("charuco:8x11:30mm:22mm:DICT_5X5_100")   # 8x11 squares, 22 mm markers
    parse_target("circles:4x11:20mm"); parse_target("acircles:4x11:20mm")
    parse_target("points:rig.csv:mm")             # any 3D point set (two or three planes …)

Spec grammar (``KIND:FIELDS``, fields separated by ``:``):

* ``chessboard:CxR:SIZE`` — C×R *inner* corners, square side SIZE;
* ``charuco:SXxSY:SQUARE:MARKER:DICT[:legacy]`` — SX×SY *squares* (OpenCV
  ``cv2.aruco.CharucoBoard``), marker side MARKER, an OpenCV dictionary name
  (``DICT_5X5_100`` …); ``legacy`` selects OpenCV's pre-4.6 layout for boards with
  an even number of rows;
* ``circles:CxR:SPACING`` — symmetric C×R circle grid, centre distance SPACING;
* ``acircles:CxR:SPACING`` — OpenCV's asymmetric circle grid (C per row, R rows,
  point (2j + i mod 2, i) × SPACING as in OpenCV's calibration sample);
* ``points:FILE.csv[:UNIT]`` — a 3D target read from a CSV with columns
  ``point_id,X,Y,Z`` or a correspondences CSV (its distinct target points).

SIZE is a positive number with an optional unit ``mm``, ``cm``, ``m``, ``in``
(``25mm``, ``0.025m``, ``25``); the target's coordinates are in that unit.

Frames: a planar target lies in its plane Z = 0; point ids run row by row from the
first corner (x right along a row, y down across rows). Chessboard colour
convention: the square between corners 0, 1, C, C+1 is black (and so is the outer
square diagonally beyond corner 0); detection uses it to fix the corner order.
"""
from __future__ import annotations

import csv
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from core.errors import RaycalError
from core.limits import MAX_TARGET_EXTENT, MAX_TARGET_POINTS

UNITS = ("mm", "cm", "m", "in")


class TargetError(RaycalError):
    """A malformed target spec or target file (one-line reason)."""


@dataclass(frozen=True, eq=False)
class Target:
    """Base class: a set of target points with ids.

    spec: the spec string that rebuilds the target; unit: coordinate unit ("" if none);
    ids: (N,) int64; points: (N, 3) float64 in ``unit``; planar: all Z = 0.
    """

    spec: str
    unit: str
    ids: np.ndarray = field(repr=False)
    points: np.ndarray = field(repr=False)

    kind = "points"
    planar = False

    def __len__(self) -> int:
        return len(self.ids)

    def points_of(self, point_ids) -> np.ndarray:
        """(M, 3) coordinates of the given ids (M,); KeyError naming an unknown id."""
        ids = np.asarray(point_ids, np.int64).reshape(-1)
        if np.array_equal(ids, self.ids):        # every point in order (a whole board)
            return self.points.copy()
        index = {int(i): k for k, i in enumerate(self.ids)}
        try:
            return self.points[[index[int(i)] for i in ids]].reshape(-1, 3)
        except KeyError as e:
            raise KeyError(f"target {self.spec} has no point id {e.args[0]}") from None


@dataclass(frozen=True, eq=False)
class Chessboard(Target):
    """C×R inner corners (cols along x, rows along y), square side ``square``."""

    cols: int = 0
    rows: int = 0
    square: float = 1.0
    kind = "chessboard"
    planar = True

    @property
    def pattern_size(self) -> tuple[int, int]:
        return (self.cols, self.rows)


@dataclass(frozen=True, eq=False)
class Charuco(Target):
    """OpenCV ChArUco board of ``squares_x`` × ``squares_y`` squares.

    Its points are the (squares_x-1)×(squares_y-1) inner chessboard corners, with
    OpenCV's ChArUco corner ids. ``board()`` builds the ``cv2.aruco.CharucoBoard``.
    """

    squares_x: int = 0
    squares_y: int = 0
    square: float = 1.0
    marker: float = 0.5
    dictionary: str = "DICT_5X5_100"
    legacy: bool = False
    kind = "charuco"
    planar = True

    def board(self):
        import cv2

        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        b = cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square, self.marker, d)
        if self.legacy:
            b.setLegacyPattern(True)
        return b


@dataclass(frozen=True, eq=False)
class CircleGrid(Target):
    """Symmetric or asymmetric (OpenCV layout) grid of C×R circle centres."""

    cols: int = 0
    rows: int = 0
    spacing: float = 1.0
    asymmetric: bool = False
    kind = "circles"
    planar = True

    @property
    def pattern_size(self) -> tuple[int, int]:
        return (self.cols, self.rows)


@dataclass(frozen=True, eq=False)
class PointTarget(Target):
    """Any 3D point set (a rig of two or three planes, a calibration object …).

    It has no image detector: its observations come from a correspondences CSV.
    """

    kind = "points"

    @property
    def planar(self) -> bool:  # type: ignore[override]
        return bool(np.all(self.points[:, 2] == 0))


# --- constructors -----------------------------------------------------------------------
def chessboard(cols: int, rows: int, square: float, unit: str = "") -> Chessboard:
    """Chessboard target; points (cols*rows, 3) at (i*square, j*square, 0), id j*cols + i."""
    _check_grid(cols, rows, "chessboard corners", minimum=2)
    _check_size(square, "square size", max(cols, rows))
    j, i = np.mgrid[0:rows, 0:cols]
    pts = np.stack([i.ravel() * square, j.ravel() * square, np.zeros(i.size)], axis=1)
    spec = f"chessboard:{cols}x{rows}:{_fmt(square)}{unit}"
    return Chessboard(spec, unit, np.arange(cols * rows, dtype=np.int64), pts.astype(float),
                      cols=int(cols), rows=int(rows), square=float(square))


def charuco(squares_x: int, squares_y: int, square: float, marker: float,
            dictionary: str = "DICT_5X5_100", unit: str = "", legacy: bool = False) -> Charuco:
    """ChArUco target; points are OpenCV's ChArUco corners (ids 0 … (sx-1)(sy-1)-1)."""
    import cv2

    _check_grid(squares_x, squares_y, "ChArUco squares", minimum=3)
    _check_size(square, "square size", max(squares_x, squares_y))
    _check_size(marker, "marker size", max(squares_x, squares_y))
    if not marker < square:
        raise TargetError(f"ChArUco marker size {_fmt(marker)} must be smaller than the "
                          f"square size {_fmt(square)}")
    name = dictionary.upper()
    if not name.startswith("DICT_") or not hasattr(cv2.aruco, name):
        known = ", ".join(n for n in dir(cv2.aruco) if n.startswith("DICT_") and n.upper() == n)
        raise TargetError(f"unknown ArUco dictionary {dictionary!r}; known: {known}")
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
    n_markers = (squares_x * squares_y) // 2
    n_dict = d.bytesList.shape[0]
    if n_markers > n_dict:
        raise TargetError(f"a {squares_x}x{squares_y} ChArUco board needs {n_markers} markers "
                          f"but {name} has only {n_dict}")
    b = cv2.aruco.CharucoBoard((squares_x, squares_y), float(square), float(marker), d)
    pts = np.asarray(b.getChessboardCorners(), float).reshape(-1, 3)
    spec = f"charuco:{squares_x}x{squares_y}:{_fmt(square)}{unit}:{_fmt(marker)}{unit}:{name}"
    if legacy:
        spec += ":legacy"
    return Charuco(spec, unit, np.arange(len(pts), dtype=np.int64), pts,
                   squares_x=int(squares_x), squares_y=int(squares_y), square=float(square),
                   marker=float(marker), dictionary=name, legacy=bool(legacy))


def circle_grid(cols: int, rows: int, spacing: float, asymmetric: bool = False,
                unit: str = "") -> CircleGrid:
    """Circle-grid target in OpenCV's point order (row by row)."""
    _check_grid(cols, rows, "circle grid", minimum=2)
    _check_size(spacing, "circle spacing", 2 * max(cols, rows))
    j, i = np.mgrid[0:rows, 0:cols]          # j: row, i: column
    x = (2 * i + j % 2) if asymmetric else i
    pts = np.stack([x.ravel() * spacing, j.ravel() * spacing, np.zeros(i.size)], axis=1)
    spec = f"{'acircles' if asymmetric else 'circles'}:{cols}x{rows}:{_fmt(spacing)}{unit}"
    return CircleGrid(spec, unit, np.arange(cols * rows, dtype=np.int64), pts.astype(float),
                      cols=int(cols), rows=int(rows), spacing=float(spacing),
                      asymmetric=bool(asymmetric))


def point_target(ids, points, unit: str = "", spec: str = "") -> PointTarget:
    """A 3D target from ids (N,) and points (N, 3) (ids unique, coordinates finite)."""
    ids = np.asarray(ids, np.int64).reshape(-1)
    pts = np.asarray(points, float).reshape(-1, 3)
    if len(ids) != len(pts) or len(ids) == 0:
        raise TargetError("a point target needs as many ids as points, at least one")
    if len(np.unique(ids)) != len(ids):
        raise TargetError("a point target's ids must be unique")
    if not np.isfinite(pts).all():
        raise TargetError("a point target's coordinates must be finite")
    return PointTarget(spec or "points", unit, ids, pts)


def read_point_target(path, unit: str = "") -> PointTarget:
    """3D target from a CSV: ``point_id,X,Y,Z`` or a correspondences CSV (distinct points).

    A correspondences CSV without ``point_id`` numbers its distinct (X, Y, Z) in order
    of first appearance, as :func:`core.io.correspondences.read_correspondences` does.
    """
    path = Path(path)
    spec = f"points:{path}" + (f":{unit}" if unit else "")
    try:
        header = next(csv.reader(path.read_text("utf-8").splitlines()), None)
    except (OSError, UnicodeDecodeError) as e:
        raise TargetError(f"cannot read target file {path}: {e}") from None
    cols = [c.strip() for c in header or []]
    if "image" in cols:
        from core.io.correspondences import read_correspondences

        ms = read_correspondences(path)
        seen: dict[int, np.ndarray] = {}
        for im in ms.images.values():
            for i, X in zip(im.point_ids, im.points):
                seen.setdefault(int(i), X)
        ids = np.array(sorted(seen), np.int64)
        return point_target(ids, np.array([seen[int(i)] for i in ids]), unit, spec)
    need = ["point_id", "X", "Y", "Z"]
    if any(c not in cols for c in need):
        raise TargetError(f"{path} line 1: a target file needs the columns point_id,X,Y,Z "
                          f"(or a correspondences CSV), got {','.join(cols)}")
    ids, pts = [], []
    rows = csv.reader(path.read_text("utf-8").splitlines())
    next(rows)
    for n, row in enumerate(rows, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) < len(cols):
            raise TargetError(f"{path} line {n}: expected {len(cols)} columns, got {len(row)}")
        rec = dict(zip(cols, row))
        try:
            ids.append(int(rec["point_id"]))
            xyz = [float(rec[c]) for c in "XYZ"]
        except ValueError:
            raise TargetError(f"{path} line {n}: point_id must be an integer and X,Y,Z "
                              f"numbers") from None
        if not np.isfinite(xyz).all():
            raise TargetError(f"{path} line {n}: coordinates must be finite")
        pts.append(xyz)
    if len(set(ids)) != len(ids):
        raise TargetError(f"{path}: point ids must be unique")
    return point_target(ids, pts, unit, spec)


# --- spec parsing ------------------------------------------------------------------------
_SIZE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Z]*)\s*$")
_GRID = re.compile(r"^\s*(\d+)\s*[xX×]\s*(\d+)\s*$")
_KINDS = {
    "chessboard": "chessboard:CxR:SIZE (e.g. chessboard:9x6:25mm)",
    "charuco": "charuco:SXxSY:SQUARE:MARKER:DICT (e.g. charuco:8x11:30mm:22mm:DICT_5X5_100)",
    "circles": "circles:CxR:SPACING (e.g. circles:4x11:20mm)",
    "acircles": "acircles:CxR:SPACING (e.g. acircles:4x11:20mm)",
    "points": "points:FILE.csv[:UNIT]",
}


def parse_target(spec: str) -> Target:
    """Build a :class:`Target` from its spec string (see the module docstring).

    Raises :class:`TargetError` (a RaycalError) with a one-line reason on a bad spec.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise TargetError("empty target spec; use e.g. chessboard:9x6:25mm")
    parts = spec.strip().split(":")
    kind = parts[0].strip().lower()
    if kind not in _KINDS:
        raise TargetError(f"unknown target kind {parts[0]!r} in {spec!r}; use one of: "
                          + "; ".join(_KINDS.values()))
    usage = _KINDS[kind]
    if kind == "points":
        if len(parts) < 2 or not parts[1]:
            raise TargetError(f"bad target spec {spec!r}: expected {usage}")
        # a Windows drive letter ("C:\...") contains a colon: keep it in the path
        rest = parts[1:]
        unit = ""
        if len(rest) >= 2 and rest[-1].strip().lower() in UNITS:
            unit = rest.pop().strip().lower()
        return read_point_target(":".join(rest), unit)
    if kind == "chessboard":
        if len(parts) != 3:
            raise TargetError(f"bad target spec {spec!r}: expected {usage}")
        c, r = _grid(parts[1], spec, usage)
        s, unit = _size(parts[2], spec, "square size")
        return chessboard(c, r, s, unit)
    if kind in ("circles", "acircles"):
        if len(parts) != 3:
            raise TargetError(f"bad target spec {spec!r}: expected {usage}")
        c, r = _grid(parts[1], spec, usage)
        s, unit = _size(parts[2], spec, "circle spacing")
        return circle_grid(c, r, s, kind == "acircles", unit)
    # charuco
    if len(parts) not in (5, 6) or (len(parts) == 6 and parts[5].strip().lower() != "legacy"):
        raise TargetError(f"bad target spec {spec!r}: expected {usage}")
    sx, sy = _grid(parts[1], spec, usage)
    sq, u1 = _size(parts[2], spec, "square size")
    mk, u2 = _size(parts[3], spec, "marker size")
    if u1 and u2 and u1 != u2:
        raise TargetError(f"bad target spec {spec!r}: square and marker sizes use different "
                          f"units ({u1}, {u2})")
    return charuco(sx, sy, sq, mk, parts[4].strip(), u1 or u2, legacy=len(parts) == 6)


def _grid(text: str, spec: str, usage: str) -> tuple[int, int]:
    m = _GRID.match(text)
    if not m:
        raise TargetError(f"bad grid size {text!r} in {spec!r}: expected CxR such as 9x6 "
                          f"({usage})")
    return int(m.group(1)), int(m.group(2))


def _size(text: str, spec: str, what: str) -> tuple[float, str]:
    m = _SIZE.match(text)
    if not m:
        raise TargetError(f"bad {what} {text!r} in {spec!r}: expected a positive number with "
                          f"an optional unit ({', '.join(UNITS)}), e.g. 25mm")
    unit = m.group(2).lower()
    if unit and unit not in UNITS:
        raise TargetError(f"unknown unit {m.group(2)!r} in {spec!r}; use one of {', '.join(UNITS)}")
    value = float(m.group(1))
    _check_size(value, what)
    return value, unit


def _check_grid(a: int, b: int, what: str, minimum: int) -> None:
    if int(a) != a or int(b) != b or a < minimum or b < minimum:
        raise TargetError(f"{what} must be at least {minimum}x{minimum}, got {a}x{b}")
    if a * b > MAX_TARGET_POINTS:
        raise TargetError(f"{what} {a}x{b} is too large: at most {MAX_TARGET_POINTS} points "
                          "(core/limits.py)")


def _check_size(v: float, what: str, cells: int = 1) -> None:
    """A positive finite size; ``cells`` of it (the target's extent) at most
    MAX_TARGET_EXTENT target units."""
    if not (np.isfinite(v) and v > 0):
        raise TargetError(f"{what} must be a positive number, got {v}")
    if v * max(cells, 1) > MAX_TARGET_EXTENT:
        raise TargetError(f"{what} {v:g} is too large: the target would span "
                          f"{v * max(cells, 1):.3g} units, at most {MAX_TARGET_EXTENT:g} "
                          "(core/limits.py)")


def _fmt(x: float) -> str:
    return f"{x:g}" if float(f"{x:g}") == x else repr(float(x))
