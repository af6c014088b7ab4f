"""Normalisation of target coordinates before any linear system (docs/algorithms.md §0).

Each grid's coordinates are centred on their own centroid (one translation per
grid) and all grids are divided by **one common** scale, so that the RMS distance
to the centroids is √2. A common scale keeps the grids' metric, which every
extraction step relies on (orthonormal rotations); per-grid scales would break it.

Synopsis::

    norm = Normalization.fit([Q0, Q1, Q2])        # each (P, 3), finite rows used
    Qn = norm.apply([Q0, Q1, Q2])                  # normalised copies
    R, t = norm.unapply_poses(Rn, tn)              # poses back in target units

Frames: a normalised grid-k point is ``(Q - c_k) / s``; the normalised model frame
is the normalised grid-0 frame, ``X_n = (X - c_0) / s``. Planar grids stay planar
(their centroid has Z = 0).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Normalization:
    """centroids: (K, 3) per-grid centroids, target units; scale: common scale s (target units)."""

    centroids: np.ndarray
    scale: float

    @classmethod
    def fit(cls, Qs: list[np.ndarray]) -> "Normalization":
        """Qs: list of K arrays (P_k, 3); NaN rows are ignored."""
        cents, sq, n = [], 0.0, 0
        for Q in Qs:
            Q = np.asarray(Q, float)
            ok = np.isfinite(Q).all(axis=1)
            c = Q[ok].mean(axis=0) if ok.any() else np.zeros(3)
            cents.append(c)
            sq += float(np.sum((Q[ok] - c) ** 2))
            n += int(ok.sum())
        rms = np.sqrt(sq / max(n, 1))
        return cls(np.array(cents), float(rms / np.sqrt(2.0)) if rms > 0 else 1.0)

    def apply(self, Qs: list[np.ndarray]) -> list[np.ndarray]:
        """Normalised copies (P_k, 3) of the K grids' coordinates."""
        return [(np.asarray(Q, float) - c) / self.scale for Q, c in zip(Qs, self.centroids)]

    def unapply_poses(self, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Poses (K,3,3), (K,3) between normalised frames → poses in target units.

        X = s X_n + c_0 and Q_n = (Q - c_k)/s give R = R_n, t = s t_n + c_0 - R_n c_k.
        """
        R = np.asarray(R, float)
        t = self.scale * np.asarray(t, float) + self.centroids[0] - np.einsum("kij,kj->ki", R,
                                                                               self.centroids)
        return R, t

    def unapply_point(self, X: np.ndarray) -> np.ndarray:
        """A point (…, 3) of the normalised model frame → model frame (target units)."""
        return self.scale * np.asarray(X, float) + self.centroids[0]
