"""Rank test for model selection (docs/algorithms.md §5.7, §10.1): singular-value spectra of the
linear systems and the verdict "looks central / axial / non-central".

The non-central planar system has nullity 1 on non-central data, 3 on axial data
(or a two-camera rig) and 8 on central data (joint 23-column T1,T2,T4 system;
5 / 2 / 1 for the single 14-column T1). Noise-free data show exact zeros; with
noise, the largest ratio between consecutive trailing singular values marks the
null-space dimension.

Synopsis::

    rep = nullity_report(table, [0, 1, 2], "noncentral_planar")
    rep.nullity, rep.verdict, rep.singular_values
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.calib.degeneracy import NULLITY_TOL, null_space_svd
from core.calib.linear_central import central_3d_design
from core.calib.linear_noncentral import noncentral_3d_design, noncentral_planar_design
from core.calib.normalize import Normalization

# (system name) → (number of grids, planar, {nullity: verdict})
SYSTEMS = {
    "noncentral_planar": (3, True, {1: "non-central", 3: "axial", 8: "central"}),
    "noncentral_planar_T1": (3, True, {1: "non-central", 2: "axial", 5: "central"}),
    "noncentral_3d_V": (3, False, {1: "non-central"}),
    "noncentral_3d": (3, False, {1: "non-central"}),
    "axial_planar_F": (2, True, {1: "axial or non-central"}),
    "axial_3d_F": (2, False, {1: "axial or non-central"}),
    "central_3d": (2, False, {1: "central"}),
    "central_3d_V": (2, False, {1: "central"}),
}


@dataclass(frozen=True)
class NullityReport:
    """system: the linear system's name (see SYSTEMS); grids: the grid indices used;
    n_pixels: common pixels; singular_values (n,) descending, normalised to s[0] = 1;
    nullity: exact-zero count (≤ 1e-8·s[0]); gap_nullity: null-space dimension at
    the largest ratio between consecutive trailing values; gap: that ratio;
    verdict: "looks central / axial / non-central" or "degenerate / unclear".
    """

    system: str
    grids: tuple[int, ...]
    n_pixels: int
    singular_values: np.ndarray
    nullity: int
    gap_nullity: int
    gap: float
    verdict: str


def design_matrix(system: str, Qs: list[np.ndarray]) -> np.ndarray:
    """Design matrix of ``system`` for the normalised grids Qs (each (P,3), same pixels)."""
    if system == "noncentral_planar":
        return noncentral_planar_design(*Qs)
    if system == "noncentral_planar_T1":
        return noncentral_planar_design(*Qs, which="T1")
    if system == "noncentral_3d_V":
        return noncentral_3d_design(*Qs, which="V")
    if system == "noncentral_3d":
        return noncentral_3d_design(*Qs)
    if system == "central_3d":
        return central_3d_design(*Qs)
    if system == "central_3d_V":
        return central_3d_design(*Qs)[:len(Qs[0]), :12]
    if system in ("axial_planar_F", "axial_3d_F"):
        planar = system == "axial_planar_F"
        h = [np.column_stack([Q[:, :2] if planar else Q, np.ones(len(Q))]) for Q in Qs]
        n = h[0].shape[1]
        return np.einsum("pj,pk->pjk", h[0], h[1]).reshape(len(h[0]), n * n)
    raise ValueError(f"unknown linear system {system!r} (one of {', '.join(SYSTEMS)})")


def spectrum(system: str, Qs: list[np.ndarray]) -> np.ndarray:
    """Normalised singular values (n,) of ``system`` on grids Qs (each (P,3) at the same pixels)."""
    Qn = Normalization.fit(Qs).apply(Qs)
    s, _ = null_space_svd(design_matrix(system, Qn))
    return s / s[0]


def nullity_report(table, grids, kind: str, max_trailing: int = 12) -> NullityReport:
    """Rank test of the linear system ``kind`` on the pixels common to ``grids``.

    table: core.calib.pixels.PixelTable; grids: indices into table.image_ids (3 for
    the non-central systems, 2 for the two-view ones); kind: a key of SYSTEMS
    (e.g. "noncentral_planar"). Returns a NullityReport for the GUI.
    """
    if kind not in SYSTEMS:
        raise ValueError(f"unknown linear system {kind!r} (one of {', '.join(SYSTEMS)})")
    ng, _, verdicts = SYSTEMS[kind]
    grids = tuple(int(g) for g in grids)
    if len(grids) != ng:
        raise ValueError(f"{kind} needs {ng} grids, {len(grids)} given")
    ps = table.common(grids)
    Qs = [table.Q[g][ps] for g in grids]
    s = spectrum(kind, Qs)
    nullity = int(np.sum(s <= NULLITY_TOL))
    tail = s[-max_trailing:]
    ratios = tail[:-1] / np.maximum(tail[1:], 1e-300)
    i = int(np.argmax(ratios))
    gap_nullity = len(tail) - 1 - i
    gap = float(ratios[i])
    n = nullity if nullity >= 1 else gap_nullity
    v = verdicts.get(n)
    verdict = f"looks {v}" if v else f"degenerate / unclear (nullity {n})"
    return NullityReport(kind, grids, len(ps), s, nullity, gap_nullity, gap, verdict)
