"""Matches between two views as data, and the edits of the match editor as pure functions.

    m = PairMatches.from_pixels((0, 1), px_a, px_b)       # (N, 2) px each, status AUTO
    m = add_match(m, (u_a, v_a), (u_b, v_b))               # a MANUAL match at the end
    m = move_match(m, 3, side=1, uv=(u, v))                # match 3's pixel in view b
    m = delete_matches(m, [0, 5])
    m.used()                                               # (N,) bool: not OUTLIER

Every function returns a new :class:`PairMatches` and leaves its input unchanged, so an
application can undo by keeping the value before. A match is ``AUTO`` (found and kept by
the matching), ``OUTLIER`` (rejected by the epipolar filter, kept for display) or
``MANUAL`` (added or moved by hand, trusted). ``residual`` is the epipolar residual in
pixels (:func:`core.sfm.matching.ray_residuals`), NaN where none was computed.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from core.sfm.errors import SfmError

AUTO, OUTLIER, MANUAL = 0, 1, 2
STATUS_NAMES = {AUTO: "auto", OUTLIER: "outlier", MANUAL: "manual"}


class MatchEditError(SfmError):
    """An edit the matches refuse (an index out of range, a non-finite pixel)."""


@dataclass(frozen=True)
class PairMatches:
    """Matches of view ``views[0]`` (a) with view ``views[1]`` (b).

    pixels_a, pixels_b: (N, 2) px; status: (N,) int8 of AUTO / OUTLIER / MANUAL;
    residual: (N,) px, NaN where unknown.
    """

    views: tuple[int, int]
    pixels_a: np.ndarray
    pixels_b: np.ndarray
    status: np.ndarray
    residual: np.ndarray

    @classmethod
    def from_pixels(cls, views, pixels_a, pixels_b, status=None, residual=None) -> "PairMatches":
        a = np.asarray(pixels_a, float).reshape(-1, 2)
        b = np.asarray(pixels_b, float).reshape(-1, 2)
        if len(a) != len(b):
            raise MatchEditError(f"{len(a)} pixels in view a but {len(b)} in view b")
        n = len(a)
        st = np.full(n, AUTO, np.int8) if status is None else np.asarray(status, np.int8).reshape(n)
        res = np.full(n, np.nan) if residual is None else np.asarray(residual, float).reshape(n)
        va, vb = (int(v) for v in views)
        if va == vb:
            raise MatchEditError(f"a match joins two different views, got view {va} twice")
        return cls((va, vb), a, b, st, res)

    def __len__(self) -> int:
        return len(self.pixels_a)

    def used(self) -> np.ndarray:
        """(N,) bool: the matches a reconstruction uses (AUTO and MANUAL)."""
        return self.status != OUTLIER

    def counts(self) -> dict[str, int]:
        return {name: int((self.status == k).sum()) for k, name in STATUS_NAMES.items()}


def _uv(uv) -> np.ndarray:
    p = np.asarray(uv, float).reshape(-1)
    if p.shape != (2,) or not np.isfinite(p).all():
        raise MatchEditError(f"a pixel is two finite numbers (u, v), got {uv!r}")
    return p


def _index(m: PairMatches, i) -> int:
    i = int(i)
    if not 0 <= i < len(m):
        raise MatchEditError(f"no match {i}: there are {len(m)}")
    return i


def add_match(m: PairMatches, uv_a, uv_b) -> PairMatches:
    """``m`` with a MANUAL match (uv_a in view a, uv_b in view b) appended."""
    return replace(m, pixels_a=np.vstack([m.pixels_a, _uv(uv_a)]),
                   pixels_b=np.vstack([m.pixels_b, _uv(uv_b)]),
                   status=np.append(m.status, np.int8(MANUAL)),
                   residual=np.append(m.residual, np.nan))


def move_match(m: PairMatches, index: int, side: int, uv) -> PairMatches:
    """``m`` with match ``index``'s pixel in view a (side 0) or b (side 1) at ``uv``; it
    becomes MANUAL and its residual unknown."""
    i, p = _index(m, index), _uv(uv)
    if side not in (0, 1):
        raise MatchEditError(f"side is 0 (view a) or 1 (view b), got {side!r}")
    a, b = m.pixels_a.copy(), m.pixels_b.copy()
    (a, b)[side][i] = p
    st, res = m.status.copy(), m.residual.copy()
    st[i], res[i] = MANUAL, np.nan
    return replace(m, pixels_a=a, pixels_b=b, status=st, residual=res)


def delete_matches(m: PairMatches, indices) -> PairMatches:
    """``m`` without the matches ``indices`` (any order, repeats allowed)."""
    idx = np.unique([_index(m, i) for i in np.atleast_1d(indices)]).astype(int)
    keep = np.ones(len(m), bool)
    keep[idx] = False
    return replace(m, pixels_a=m.pixels_a[keep], pixels_b=m.pixels_b[keep],
                   status=m.status[keep], residual=m.residual[keep])


def set_status(m: PairMatches, indices, status: int) -> PairMatches:
    """``m`` with the matches ``indices`` given ``status`` (AUTO, OUTLIER or MANUAL)."""
    if status not in STATUS_NAMES:
        raise MatchEditError(f"unknown match status {status!r}")
    st = m.status.copy()
    st[[_index(m, i) for i in np.atleast_1d(indices)]] = status
    return replace(m, status=st)
