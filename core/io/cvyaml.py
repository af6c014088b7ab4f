"""A reader of the OpenCV ``FileStorage`` YAML that camera files use, in pure Python.

``cv2.FileStorage`` must not read untrusted text: some malformed documents corrupt its
heap and abort the process (found by ``benchmarks/fuzz.py``). This reader takes the
subset that OpenCV writes for calibration files::

    %YAML:1.0            (or %YAML 1.2; optional)
    ---
    model: pinhole
    camera_matrix: !!opencv-matrix
       rows: 3
       cols: 3
       dt: d
       data: [ 1., 0., 2., ...        (may continue on the following lines)
           ... ]
    theta_max: 1.5

Top-level ``KEY: VALUE`` entries: a scalar (number or string, quotes optional), a flow
sequence ``[ ... ]`` (numbers), or an ``!!opencv-matrix`` block. Other indented blocks
(maps, ``!!opencv-nd-matrix``, sequences of maps that other programs write beside the
camera) are skipped. Everything else raises :class:`CvYamlError` with the line.

    doc = read_cv_yaml(text)      # {key: float | int | str | list | np.ndarray | None}
"""
from __future__ import annotations

import re

import numpy as np

from core.errors import RaycalError

_DTYPES = {"u": np.uint8, "c": np.int8, "w": np.uint16, "s": np.int16, "i": np.int32,
           "f": np.float32, "d": np.float64}
_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_\-]*)\s*:(?:\s+(.*))?$")
_SPECIAL = {".nan": np.nan, ".inf": np.inf, "+.inf": np.inf, "-.inf": -np.inf}
#: largest matrix accepted (elements): camera files hold small ones
MAX_ELEMENTS = 1_000_000


class CvYamlError(RaycalError):
    """Not an OpenCV FileStorage YAML document of the supported subset (with the line)."""


def _strip_comment(line: str) -> str:
    out, quote = [], None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#" and (i == 0 or line[i - 1].isspace()):
            break
        out.append(ch)
    return "".join(out).rstrip()


def _number(tok: str):
    """int or float of a YAML scalar token, else None."""
    t = tok.strip()
    low = t.lower()
    if low in _SPECIAL:
        return _SPECIAL[low]
    if re.fullmatch(r"[-+]?\d+", t):
        return int(t)
    if re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?", t):
        return float(t)
    return None


def _scalar(tok: str):
    t = tok.strip()
    n = _number(t)
    if n is not None:
        return n
    if len(t) >= 2 and t[0] == t[-1] and t[0] in "\"'":
        return t[1:-1]
    return t


def _sequence(text: str, lineno: int) -> list:
    inner = text.strip()
    if not (inner.startswith("[") and inner.endswith("]")):
        raise CvYamlError(f"line {lineno}: expected a sequence [ ... ]")
    inner = inner[1:-1].strip()
    if not inner:
        return []
    if "[" in inner or "]" in inner or "{" in inner:
        raise CvYamlError(f"line {lineno}: nested sequences are not supported")
    vals = []
    for tok in inner.split(","):
        n = _number(tok)
        if n is None:
            raise CvYamlError(f"line {lineno}: {tok.strip()[:20]!r} is not a number")
        vals.append(n)
    return vals


def _gather(lines, i: int, text: str) -> tuple[str, int]:
    """A flow sequence starting in ``text`` (line i) and continued on the next lines
    until its brackets balance; returns (the text, index of the next line)."""
    while text.count("[") > text.count("]"):
        i += 1
        if i >= len(lines):
            raise CvYamlError("unterminated sequence [ ... ] at the end of the file")
        text += " " + lines[i][1]
    return text, i + 1


def _matrix(block: list[tuple[int, str]], key: str, lineno: int) -> np.ndarray:
    fields: dict[str, object] = {}
    j = 0
    while j < len(block):
        n, line = block[j]
        m = _KEY.match(line.strip())
        if not m:
            raise CvYamlError(f"line {n}: expected rows, cols, dt or data in matrix {key}")
        name, rest = m.group(1), (m.group(2) or "").strip()
        if name in fields:
            raise CvYamlError(f"line {n}: {name} appears twice in matrix {key}")
        if name == "data":
            text, nxt = _gather([(k, ln.strip()) for k, ln in block], j, rest)
            fields["data"] = _sequence(text, n)
            j = nxt
            continue
        fields[name] = _scalar(rest)
        j += 1
    rows, cols, dt, data = (fields.get(k) for k in ("rows", "cols", "dt", "data"))
    if not (isinstance(rows, int) and isinstance(cols, int) and rows >= 0 and cols >= 0):
        raise CvYamlError(f"line {lineno}: matrix {key} needs integer rows and cols")
    if rows * cols > MAX_ELEMENTS:
        raise CvYamlError(f"line {lineno}: matrix {key} is too large ({rows}x{cols})")
    if not isinstance(dt, str) or dt not in _DTYPES:
        raise CvYamlError(f"line {lineno}: matrix {key} has dt {dt!r}; use one of "
                          f"{', '.join(_DTYPES)} (one channel)")
    if not isinstance(data, list) or len(data) != rows * cols:
        got = len(data) if isinstance(data, list) else "no"
        raise CvYamlError(f"line {lineno}: matrix {key} is {rows}x{cols} but has {got} data "
                          "values")
    kind = np.dtype(_DTYPES[dt]).kind
    if kind in "iu" and any(not isinstance(v, int) for v in data):
        raise CvYamlError(f"line {lineno}: matrix {key} of integers (dt {dt}) has a "
                          "non-integer value")
    try:
        return np.array(data, dtype=np.float64 if kind == "f" else object).astype(
            _DTYPES[dt]).reshape(rows, cols)
    except (OverflowError, ValueError):
        raise CvYamlError(f"line {lineno}: matrix {key}: a value does not fit dt {dt}") from None


def read_cv_yaml(text: str) -> dict:
    """The top-level entries of an OpenCV FileStorage YAML document (see the module
    docstring); CvYamlError with the line on anything else."""
    if "\x00" in text:
        raise CvYamlError("not a text file (it holds NUL bytes)")
    raw = text.splitlines()
    lines = []
    for n, line in enumerate(raw, 1):
        line = _strip_comment(line.replace("\t", " "))
        if line.strip():
            lines.append((n, line))
    if lines and lines[0][1].startswith("%YAML"):
        lines = lines[1:]
    if lines and lines[0][1].strip() == "---":
        lines = lines[1:]
    if not lines:
        raise CvYamlError("the document is empty")
    doc: dict = {}
    i = 0
    while i < len(lines):
        n, line = lines[i]
        if line[0].isspace():
            raise CvYamlError(f"line {n}: unexpected indentation")
        if line.strip() in ("---", "...") or line.startswith("%"):
            raise CvYamlError(f"line {n}: one document only")
        m = _KEY.match(line)
        if not m:
            raise CvYamlError(f"line {n}: expected KEY: VALUE")
        key, rest = m.group(1), (m.group(2) or "").strip()
        if key in doc:
            raise CvYamlError(f"line {n}: {key} appears twice")
        j = i + 1
        block = []
        if not rest.startswith("["):
            while j < len(lines) and lines[j][1][0].isspace():
                block.append(lines[j])
                j += 1
        if rest == "!!opencv-matrix":
            doc[key] = _matrix(block, key, n)
        elif block or rest.startswith("!!") or rest.startswith("{") or rest in ("|", ">"):
            doc[key] = None                         # a block this reader does not need
            if rest.startswith("{"):
                while rest.count("{") > rest.count("}") and j < len(lines):
                    rest += lines[j][1]
                    j += 1
        elif rest.startswith("["):
            seq, j = _gather([(k, ln) for k, ln in lines], i, rest)
            try:
                doc[key] = _sequence(seq, n)
            except CvYamlError:
                doc[key] = None                     # a sequence of strings or maps: skipped
        else:
            doc[key] = _scalar(rest) if rest else None
        i = j
    return doc
