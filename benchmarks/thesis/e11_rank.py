"""E11: rank behaviour of the linear systems (thesis Table A.1) and the minimum pixel
counts at which each system or solver becomes unique."""
from __future__ import annotations

import numpy as np

from core.calib import axial_planar, central_planar, noncentral_planar
from core.calib.degeneracy import NULLITY_TOL, DegenerateConfiguration
from core.calib.linear_noncentral import noncentral_3d
from core.calib.nullity import spectrum
from core.sim.truth import make_truth, pose_errors

from .common import Section


def min_pixels(system: str, kind: str, planar: bool, ng: int, target: int, top=80) -> int:
    """Smallest number of pixels for which ``system`` reaches nullity ``target`` (1 = unique)
    on noise-free data of camera ``kind``."""
    tr = make_truth(kind, K=ng, n=top, planar=planar, seed=5)
    for P in range(2, top + 1):
        s = spectrum(system, [tr.Q[k][:P] for k in range(ng)])
        if int(np.sum(s <= NULLITY_TOL)) <= target:
            return P
    return -1


def min_pixels_solver(solver, kind, planar, ng, top=40, as_list=False) -> int:
    """Smallest number of pixels for which a linear solver recovers the poses exactly."""
    tr = make_truth(kind, K=ng, n=top, planar=planar, seed=5)
    for P in range(3, top + 1):
        try:
            Qs = [tr.Q[k][:P] for k in range(ng)]
            res = solver(Qs) if as_list else solver(*Qs)
        except (DegenerateConfiguration, ValueError, np.linalg.LinAlgError):
            continue
        rot, trn = pose_errors(res.R, res.t, tr.R, tr.t)
        if rot < 1e-6 and trn < 1e-6:
            return P
    return -1


def e11(quick=False) -> Section:
    sec = Section("E11", "Linear-system rank behaviour (thesis Table A.1) and minimum pixel counts",
                  "noise-free synthetic per-pixel data (core/sim/truth.py) of each class; "
                  "nullity = number of singular values ≤ 1e-8·s₀ of the normalised design "
                  "matrix. Nullity table: `benchmarks/linear_calibration.py` (printed below); "
                  "minimum counts: the smallest pixel count at which the system's nullity "
                  "reaches 1 / the solver recovers the poses exactly.")
    rows = [
        ["2D NC (2D camera)", 12, "—", "2D cameras not implemented"],
        ["3D NC, 3D grid (joint V,W, 53 col.)", 29,
         min_pixels("noncentral_3d", "noncentral", False, 3, 1), "design nullity 1"],
        ["3D NC, 3D grid (`noncentral_3d` exact)", 29,
         min_pixels_solver(noncentral_3d, "noncentral", False, 3), "solver (guard: 27)"],
        ["3D NC planar, joint (23 col.)", 11,
         min_pixels("noncentral_planar", "noncentral", True, 3, 1), "design nullity 1"],
        ["3D NC planar (`noncentral_planar` exact)", 11,
         min_pixels_solver(noncentral_planar, "noncentral", True, 3), "solver"],
        ["2D central", 6, "—", "2D cameras not implemented"],
        ["central planar (per homography)", 4,
         min_pixels_solver(central_planar, "central", True, 3, as_list=True),
         "solver, 3 grids (guard: 4)"],
        ["central 3D grid (V,W, 20 col.)", 10,
         min_pixels("central_3d", "central", False, 2, 1), "design nullity 1"],
        ["axial planar (triplets)", 12,
         min_pixels_solver(axial_planar, "axial", True, 3), "solver (guard: 12)"],
        ["generalised E (17 / 26)", "17 (26)", "—", "SfM (E8) not built yet"],
    ]
    sec.tables.append(("Minimum pixel counts:", ["system", "thesis", "ours", "how measured"],
                       rows))
    sec.notes.append("Nullities (thesis Table A.1 / docs/algorithms.md §5.7 in the 'reference' "
                     "column) — "
                     "printed by `linear_calibration.nullity_table()` right after this section.")
    return sec
