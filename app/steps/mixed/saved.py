"""The mixed-camera pair as saved in a session's GUI state, read back with checks.

    {"images": [path1, path2], "kinds": ["para", "persp"], "pairs": [[u1, v1, u2, v2], …],
     "planes": [0, …], "ransac": true, "threshold": 1.5}

A malformed entry (a hand-edited or damaged session) is ignored rather than half-loaded.
"""
from __future__ import annotations

from dataclasses import dataclass
from numbers import Real

import numpy as np


@dataclass(frozen=True)
class SavedPair:
    """images: up to two paths (None: no image); pairs (N, 4) px; planes (N,) int (−1: none)."""

    images: tuple
    kinds: tuple[str, str]
    pairs: np.ndarray
    planes: np.ndarray
    ransac: bool
    threshold: float


def _is_number(x) -> bool:
    return isinstance(x, Real) and not isinstance(x, bool)


def saved_pair(d: dict, known_kinds) -> SavedPair | None:
    """The pair of a GUI-state dict, or None when it is malformed. known_kinds: the camera
    kinds the step offers."""
    kinds, rows = d.get("kinds"), d.get("pairs", [])
    if not (isinstance(kinds, (list, tuple)) and len(kinds) == 2
            and all(isinstance(k, str) and k in known_kinds for k in kinds)):
        return None
    if not (isinstance(rows, list) and all(isinstance(r, list) and len(r) == 4
                                           and all(_is_number(x) for x in r) for r in rows)):
        return None
    labels = d.get("planes", [-1] * len(rows))
    if not (isinstance(labels, list) and all(_is_number(x) for x in labels)):
        return None
    threshold = d.get("threshold", 1.5)
    images = d.get("images", [])
    pairs = np.array(rows, float).reshape(-1, 4)
    planes = (np.array(labels, int) if len(labels) == len(rows) else np.full(len(rows), -1))
    paths = tuple(p if isinstance(p, str) and p else None
                  for p in (images if isinstance(images, list) else [])[:2])
    return SavedPair(paths,
                     (kinds[0], kinds[1]), pairs, planes, bool(d.get("ransac", True)),
                     float(threshold) if _is_number(threshold) else 1.5)
