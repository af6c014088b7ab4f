"""Fuzzing the file loaders: strategies and one-shot checks shared by
``tests/core/test_loader_fuzz.py`` and ``tests/core/test_session_fuzz.py`` (bounded,
derandomised; they load this file by its path) and ``benchmarks/fuzz.py`` (many more
examples, a table of outcomes).

Each loader has a ``check`` that writes one document to a file and loads it: it returns
``"accepted"`` when the loader returns its result, ``"refused"`` when it raises its one
error type with a one-line reason, and lets every other exception through (a defect).
Each loader has several strategies: arbitrary bytes, a valid document damaged byte-wise,
and well-typed-but-wrong documents (the right format with wrong fields or values).
"""
from __future__ import annotations

import atexit
import io
import json
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from core.epipolar.pairfile import PairFileError, read_pairs
from core.io.correspondences import CorrespondenceError, read_correspondences
from core.io.model_io import ModelFileError, load_model, model_json, model_yaml
from core.io.raytable import CSV_HEADER, RayTableError, load_ray_table, ray_table, save_ray_table
from core.matches import MatchSet
from core.models import (DivisionModel, FisheyeModel, GenericModel, ParaCatadioptricModel,
                         PinholeModel, UnifiedModel)

_DIR = Path(tempfile.mkdtemp(prefix="raycal-fuzz-"))
atexit.register(shutil.rmtree, _DIR, ignore_errors=True)


def _file(name: str, data: bytes) -> Path:
    p = _DIR / name
    p.write_bytes(data)
    return p


def _outcome(load, error: type, path: Path, check=None) -> str:
    try:
        result = load(path)
    except error as e:
        if "\n" in str(e) or not str(e).strip():
            raise AssertionError(f"{error.__name__} without a one-line reason: {e!r}") from None
        return "refused"
    if check is not None:
        check(result)
    return "accepted"


# --- valid documents the mutations start from --------------------------------------------
SIZE = (12, 9)
PINHOLE = PinholeModel(fx=10.0, fy=11.0, cx=5.5, cy=4.0, image_size=SIZE, k1=-0.1, k2=0.01,
                       p1=0.001, p2=-0.001, k3=0.0)
FISHEYE = FisheyeModel(fx=6.0, fy=6.0, cx=5.5, cy=4.0, image_size=SIZE, k1=0.01, k2=0.0,
                       k3=0.0, k4=0.0)


def _models() -> list:
    out = [PINHOLE, FISHEYE,
           UnifiedModel(xi=0.8, fx=6.0, fy=6.0, cx=5.5, cy=4.0, image_size=SIZE),
           DivisionModel(cx=5.5, cy=4.0, f=6.0, xi_d=-0.01, image_size=SIZE),
           ParaCatadioptricModel(r=4.0, x0=5.5, y0=4.0, image_size=SIZE)]
    uu, vv = np.meshgrid(np.arange(0, SIZE[0], 3.0), np.arange(0, SIZE[1], 3.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = PINHOLE.unproject(px)
    out.append(GenericModel(px, o, d, image_size=SIZE, kind="central", center=np.zeros(3)))
    return out


MODELS = _models()
MODEL_DICTS = [json.loads(model_json(m)) for m in MODELS]
YAML_TEXTS = [model_yaml(PINHOLE), model_yaml(FISHEYE)]

CORR_TEXT = ("image,u,v,X,Y,Z,point_id\n"
             "a,1.5,2.25,0,0,0,0\na,3,4,1,0,0,1\nb,5,6,0,0,0,0\nb,7.5,8,1,0,0,1\n")
PAIR_TEXT = "u1,v1,u2,v2,plane\n1,2,3,4,-1\n5.5,6,7,8,0\n9,10,11,12.25,\n"


def _npz_bytes(arrays: dict) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


RAY_TABLE = ray_table(model=PINHOLE, R=np.stack([np.eye(3)] * 2), t=[[0, 0, 5.0], [1, 0, 6.0]],
                      dense=True)
RAY_NPZ = _npz_bytes(RAY_TABLE)
_save = _DIR / "base.csv"
save_ray_table(_save, {k: v for k, v in RAY_TABLE.items() if "map" not in k})
RAY_CSV = _save.read_bytes()


# --- the checks -------------------------------------------------------------------------------
def _is_matchset(ms) -> None:
    assert isinstance(ms, MatchSet) and len(ms) > 0


def check_correspondences(data: bytes, image_size=None) -> str:
    return _outcome(lambda p: read_correspondences(p, image_size=image_size),
                    CorrespondenceError, _file("c.csv", data), _is_matchset)


def check_raytable_npz(data: bytes) -> str:
    return _outcome(load_ray_table, RayTableError, _file("r.npz", data))


def check_raytable_csv(data: bytes) -> str:
    def shapes(t):
        assert t["pixels"].shape[1:] == (2,) and t["origins"].shape[1:] == (3,)
    return _outcome(load_ray_table, RayTableError, _file("r.csv", data), shapes)


def check_model_json(data: bytes) -> str:
    return _outcome(load_model, ModelFileError, _file("m.json", data))


def check_model_yaml(data: bytes) -> str:
    return _outcome(load_model, ModelFileError, _file("m.yaml", data))


def check_pairs(data: bytes) -> str:
    def shapes(r):
        pairs, planes = r
        assert pairs.shape[1:] == (4,) and len(planes) == len(pairs)
    return _outcome(read_pairs, PairFileError, _file("p.csv", data), shapes)


# --- strategies --------------------------------------------------------------------------------
def damaged(base: bytes):
    """``base`` cut at some byte, or some bytes of it overwritten."""
    return st.tuples(st.integers(0, len(base) - 1), st.binary(min_size=1, max_size=8),
                     st.booleans()).map(
        lambda a: base[:a[0]] if a[2] else base[:a[0]] + a[1] + base[a[0] + len(a[1]):])


CELLS = (st.sampled_from(["", "0", "1", "-1", "2.5", "nan", "inf", "-inf", "1e400", "1e302",
                          "-1e302", "1e6", "1000001", "9223372036854775807",
                          "9223372036854775808", "-9223372036854775809", "abc", " 3 ", "0x10",
                          "1_000", "1e-320", '"4"', "a,b", "é"])
         | st.integers(-2**70, 2**70).map(str)
         | st.floats(allow_nan=True, allow_infinity=True).map(repr)
         | st.text(max_size=5))


def csv_documents(columns: tuple[str, ...], extra=("point_id", "plane", "junk", "")):
    """Headed CSV text of ``columns`` (some dropped, doubled or reordered, maybe an extra
    column) and rows of odd cells (rows may have too few or too many)."""
    header = st.lists(st.sampled_from(columns + tuple(extra)), min_size=0, max_size=9).flatmap(
        lambda drop: st.permutations(list(columns) + drop))
    return st.tuples(header, st.lists(st.lists(CELLS, min_size=0, max_size=10), max_size=6),
                     st.sampled_from(["\n", "\r\n"])).map(
        lambda a: (",".join(a[0]) + a[2] + "".join(",".join(r) + a[2] for r in a[1])
                   ).encode("utf-8"))


def number_rows(columns: tuple[str, ...], image_col: bool = False):
    """The right header and well-formed rows of extreme numbers."""
    num = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from(
        [1e302, -1e302, 1e6, -0.5, 0.0, 1e300, 5e-324])

    def text(rows):
        lines = [",".join(columns)]
        for r in rows:
            cells = [repr(x) for x in r]
            if image_col:
                cells[0] = "img"
            lines.append(",".join(cells))
        return ("\n".join(lines) + "\n").encode()
    return st.lists(st.lists(num, min_size=len(columns), max_size=len(columns)),
                    min_size=1, max_size=5).map(text)


_id = st.integers(-2**70, 2**70)
correspondence_rows = st.lists(
    st.tuples(st.sampled_from(["a", "b", "c"]),
              st.floats(-2e6, 2e6) | st.sampled_from([1e302, -0.5, 12.0, 11.5]),
              st.floats(-2e6, 2e6), st.floats(-1e10, 1e10), st.floats(-1, 1), st.just(0.0),
              _id | st.integers(0, 3)),
    min_size=1, max_size=6).map(
    lambda rows: ("image,u,v,X,Y,Z,point_id\n" + "".join(
        f"{r[0]},{r[1]!r},{r[2]!r},{r[3]!r},{r[4]!r},{r[5]!r},{r[6]}\n" for r in rows)).encode())

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats(allow_nan=True)
    | st.text(max_size=8),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=6), kids,
                                                              max_size=4),
    max_leaves=12)


def _mutated_dict(args) -> bytes:
    base, key, value, delete = args
    d = json.loads(json.dumps(base))
    keys = sorted(d)
    k = keys[key % len(keys)]
    if delete:
        del d[k]
    elif isinstance(d[k], list) and d[k] and isinstance(value, (int, float, str, type(None))):
        d[k] = json.loads(json.dumps(d[k]))
        flat = d[k]
        while isinstance(flat, list) and flat and isinstance(flat[0], list):
            flat = flat[0]
        if isinstance(flat, list) and flat:
            flat[0] = value                               # one element of an array
        else:
            d[k] = value
    else:
        d[k] = value
    return json.dumps(d, allow_nan=True).encode()


model_dicts = st.tuples(st.sampled_from(MODEL_DICTS), st.integers(0, 40), json_values,
                        st.booleans()).map(_mutated_dict)
json_documents = json_values.map(lambda v: json.dumps(v, allow_nan=True).encode())

YAML_VALUES = (st.sampled_from(["", " [ 1, 2 ]", " abc", " !!opencv-matrix", " 3", " -1",
                                " 1e400", " .nan", " [ ]", " { a: 1 }", " d", " i", " u", " f",
                                " 100000000000", " 2", " 1", " 0", " [ 1, 2, 3, 4, 5, 6, 7 ]",
                                " \"x\"", " [ .nan, 1 ]", " [ 640, 480, 3 ]", " 1.5", " -5"])
               | st.text(max_size=6))


def _mutated_yaml(args) -> bytes:
    text, line, value, delete = args
    lines = text.splitlines()
    i = line % len(lines)
    if i < 2:                                   # keep the "%YAML:1.0" and "---" lines
        i = 2 + line % (len(lines) - 2)
    if delete:
        del lines[i]
    elif ":" in lines[i]:
        lines[i] = lines[i].split(":", 1)[0] + ":" + value
    else:
        lines[i] = value
    return ("\n".join(lines) + "\n").encode("utf-8", "surrogatepass")


yaml_documents = st.tuples(st.sampled_from(YAML_TEXTS), st.integers(0, 60), YAML_VALUES,
                           st.booleans()).map(_mutated_yaml)

ODD_ARRAYS = st.sampled_from([
    np.zeros(3), np.zeros((2, 3)), np.zeros((0, 3)), np.zeros((4, 2)), np.array("central"),
    np.array("axial"), np.array("bogus"), np.array(["a", "b"]), np.zeros((2, 2), np.complex128),
    np.zeros(0), np.array([1e300, -np.inf, np.nan]), np.zeros((2, 3, 4), np.int8),
    np.array([True]), np.array(3.0), np.zeros((1, 3, 3)), np.zeros((5, 5, 3)),
    np.array([b"bytes"]), np.zeros((3, 3))])


def _mutated_npz(args) -> bytes:
    key, value, delete, extra = args
    t = dict(RAY_TABLE)
    k = sorted(t)[key % len(t)]
    if delete:
        del t[k]
    else:
        t[k] = value
    if extra:
        t["extra"] = value
    return _npz_bytes(t)


npz_documents = st.tuples(st.integers(0, 30), ODD_ARRAYS, st.booleans(), st.booleans()).map(
    _mutated_npz)


@dataclass(frozen=True)
class Loader:
    name: str
    check: object
    error: type
    strategies: tuple          # (label, strategy of bytes)


LOADERS = (
    Loader("correspondences CSV", check_correspondences, CorrespondenceError, (
        ("bytes", st.binary(max_size=400)),
        ("damaged", damaged(CORR_TEXT.encode())),
        ("csv", csv_documents(("image", "u", "v", "X", "Y", "Z"))),
        ("rows", correspondence_rows))),
    Loader("correspondences CSV with --size", lambda b: check_correspondences(b, SIZE),
           CorrespondenceError, (("rows", correspondence_rows),
                                 ("damaged", damaged(CORR_TEXT.encode())))),
    Loader("ray table NPZ", check_raytable_npz, RayTableError, (
        ("bytes", st.binary(max_size=400)),
        ("damaged", damaged(RAY_NPZ)),
        ("arrays", npz_documents))),
    Loader("ray table CSV", check_raytable_csv, RayTableError, (
        ("bytes", st.binary(max_size=400)),
        ("damaged", damaged(RAY_CSV)),
        ("csv", csv_documents(tuple(CSV_HEADER.split(",")))),
        ("rows", number_rows(tuple(CSV_HEADER.split(",")))))),
    Loader("model JSON", check_model_json, ModelFileError, (
        ("bytes", st.binary(max_size=400)),
        ("json", json_documents),
        ("fields", model_dicts))),
    Loader("model YAML", check_model_yaml, ModelFileError, (
        ("bytes", st.binary(max_size=400)),
        ("damaged", damaged(YAML_TEXTS[0].encode())),
        ("fields", yaml_documents))),
    Loader("epipolar pair CSV", check_pairs, PairFileError, (
        ("bytes", st.binary(max_size=400)),
        ("damaged", damaged(PAIR_TEXT.encode())),
        ("csv", csv_documents(("u1", "v1", "u2", "v2"))),
        ("rows", number_rows(("u1", "v1", "u2", "v2", "plane"))))),
)


def base_outcomes() -> dict[str, str]:
    """Each loader on its valid base document (all must be accepted)."""
    return {"correspondences": check_correspondences(CORR_TEXT.encode(), SIZE),
            "npz": check_raytable_npz(RAY_NPZ), "raycsv": check_raytable_csv(RAY_CSV),
            **{f"json {d['model']}": check_model_json(json.dumps(d).encode())
               for d in MODEL_DICTS},
            **{f"yaml {i}": check_model_yaml(t.encode()) for i, t in enumerate(YAML_TEXTS)},
            "pairs": check_pairs(PAIR_TEXT.encode())}
