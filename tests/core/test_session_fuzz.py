"""Fuzzing the session loader: whatever bytes or well-typed-but-wrong documents a
session folder holds, load_session either returns a Session or raises SessionError
(one line) — never another exception."""
from __future__ import annotations

import io
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from core.io.session import Session, SessionError, load_session, save_session  # noqa: E402
from core.matches import ImageMatches, MatchSet  # noqa: E402
from fuzzing import strategies  # noqa: E402

FUZZ = settings(max_examples=200, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _base() -> tuple[dict, bytes]:
    """A valid session's document and sidecar bytes."""
    ms = MatchSet(target="chessboard:3x2:10mm", image_size=(32, 24))
    for k in range(2):
        ms.add_image(ImageMatches.new(f"img{k}", np.arange(12.0).reshape(6, 2) + k, np.arange(6),
                                      np.arange(18.0).reshape(6, 3)))
    with tempfile.TemporaryDirectory() as d:
        folder = save_session(Path(d) / "base", Session(
            ms, calibrations={"pinhole": {"model": {"model": "pinhole"}, "R": np.eye(3)}},
            chosen="pinhole", settings={"fov": 90}))
        tree = json.loads((folder / "session.json").read_text())
        side = (folder / tree["arrays"]).read_bytes()
    return tree, side


BASE_TREE, BASE_SIDE = _base()


def _load(doc: bytes, side: bytes, name=None):
    d = tempfile.mkdtemp(prefix="fuzz-")
    try:
        folder = Path(d) / "f.raycal"
        folder.mkdir()
        (folder / "session.json").write_bytes(doc)
        (folder / (name or BASE_TREE["arrays"])).write_bytes(side)
        try:
            s = load_session(folder)
        except SessionError as e:
            assert "\n" not in str(e)
            return None
        assert isinstance(s, Session)
        return s
    finally:
        shutil.rmtree(d, ignore_errors=True)


json_values = strategies.json_values

# Paths into the valid document whose value a test replaces.
PATHS = [("version",), ("arrays",), ("matches",), ("calibrations",), ("chosen",), ("settings",),
         ("matches", "target"), ("matches", "image_size"), ("matches", "images"),
         ("matches", "images", 0), ("calibrations", "pinhole"),
         ("calibrations", "pinhole", "R")]
PATHS += [("matches", "images", 0, k) for k in BASE_TREE["matches"]["images"][0]]
PATHS += [("matches", "images", 1, "extra", k) for k in BASE_TREE["matches"]["images"][1]["extra"]]


def _replace(tree, path, value):
    tree = json.loads(json.dumps(tree))
    node = tree
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return tree


@FUZZ
@given(st.binary(max_size=400))
def test_arbitrary_bytes_as_session_json(doc):
    _load(doc, BASE_SIDE)


@FUZZ
@given(st.binary(max_size=400))
def test_arbitrary_bytes_as_the_sidecar(side):
    _load(json.dumps(BASE_TREE).encode(), side)


@FUZZ
@given(st.integers(0, len(BASE_SIDE) - 1), st.binary(min_size=1, max_size=8), st.booleans())
def test_damaged_sidecar_bytes(at, junk, cut):
    side = BASE_SIDE[:at] if cut else BASE_SIDE[:at] + junk + BASE_SIDE[at + len(junk):]
    _load(json.dumps(BASE_TREE).encode(), side)


@FUZZ
@given(st.sampled_from(PATHS), json_values)
def test_well_typed_json_with_wrong_fields(path, value):
    _load(json.dumps(_replace(BASE_TREE, path, value)).encode(), BASE_SIDE)


@FUZZ
@given(st.dictionaries(st.text(max_size=4), st.one_of(
    st.just(np.zeros(3)), st.just(np.array(["a", "b"])), st.just(np.zeros((2, 2), np.complex128)),
    st.just(np.zeros(0)), st.just(np.array([1e300, -np.inf, np.nan])),
    st.just(np.zeros((2, 3, 4), np.int8)), st.just(np.array([True]))),
    min_size=1, max_size=4))
def test_sidecars_with_other_arrays(arrays):
    buf = io.BytesIO()
    np.savez(buf, **{f"a{k}": v for k, v in enumerate(arrays.values())})
    _load(json.dumps(BASE_TREE).encode(), buf.getvalue())


def test_the_base_document_loads():
    """The fuzzers start from a session that does load (else they test nothing)."""
    s = _load(json.dumps(BASE_TREE).encode(), BASE_SIDE)
    assert s is not None and s.matches.ids() == ["img0", "img1"]
