"""E1: non-central calibration of a 3-camera rig (thesis §4.3.2, Table 4.5)."""
from __future__ import annotations

import numpy as np

from core.calib import noncentral_planar
from core.sim import make_camera

from .baseline import rig_compare, rig_scene, tile_centres, zhang_per_tile
from .common import PITCH, SIGMA, Section, linear_errors


THESIS_E1 = [(1, 0.0117, 0.0359, 0.56, 3.04, 2.78), (2, 0.0149, 0.0085, 0.44, 2.80, 2.17),
             (3, 0.0088, 0.0249, 0.53, 2.59, 1.16)]


def e1(quick=False, sigma=SIGMA) -> Section:
    n_side = 30 if quick else 48
    sec = Section("E1", "Non-central calibration of a 3-camera rig (thesis §4.3.2, Table 4.5)",
                  "simulator `rig` (3 pinholes, non-collinear centres, tiles of a 640×480 "
                  "image), "
                  f"3 planar grids 24×24 units at 12–23 units, per-pixel matches on a "
                  f"{n_side}×{int(n_side * 0.75)} lattice, σ = {sigma / PITCH:.1%} pitch on the "
                  "grid coordinates; `noncentral_planar` (algorithms.md §2.3) vs per-camera "
                  "plane-based pinhole calibration (`calibrate_parametric(…, \"pinhole\")` per "
                  "tile); grid 1 fixes the frame in both.")
    cam = make_camera("rig", seed=0)
    out = {}
    for tag, s in (("noisy", sigma), ("exact", 0.0)):
        D = rig_scene(cam, 0, n_side, s)
        ps = D.table.common([0, 1, 2])
        res = noncentral_planar(*D.table.Q[[0, 1, 2]][:, ps])
        rot, tr, ang, o, d = linear_errors(res, D, ps, "noncentral")
        cg = tile_centres(cam, D.table.pixels[ps], o[ps], d[ps])
        zh = zhang_per_tile(cam, D.table, [0, 1, 2])
        rows = rig_compare(D.table, res.R, res.t, cg, zh, D.scene)
        true_c = [D.centre_in_grid0(c) for c in cam.centers]
        cerr = max(np.linalg.norm(c - tc) for c, tc in zip(cg, true_c)) / D.scene * 100
        out[tag] = (rows, rot, tr, ang, cerr, len(ps), D.scene)
    rows, rot, tr, ang, cerr, n, scene = out["noisy"]
    tab = []
    for th, ours in zip(THESIS_E1, rows):
        tab.append([th[0]] + [v for pair in zip(th[1:], ours[1:]) for v in pair])
    hdr = ["camera"] + [f"{m} {w}" for m in ("R₂ (rad)", "R₃ (rad)", "t₂ (% scene)",
                                              "t₃ (% scene)", "centre (% scene)")
                        for w in ("thesis", "ours")]
    sec.tables.append(("Generic (non-central, linear) vs per-camera plane-based calibration:",
                       hdr, tab))
    sec.tables.append(("Both against the ground truth (ours only):",
                       ["σ (pitch)", "common pixels", "scene (units)", "max rot. err (rad)",
                        "max t err (% scene)", "ray angle RMS (rad)", "max centre err (% scene)"],
                       [[sigma / PITCH, n, scene, rot, tr, ang, cerr],
                        [0.0, out["exact"][5], out["exact"][6]] + list(out["exact"][1:5])]))
    ex_rows = out["exact"][0]
    sec.exact += [("E1 generic vs truth: max rotation error (rad)", out["exact"][1]),
                  ("E1 generic vs truth: max translation error (% scene)", out["exact"][2]),
                  ("E1 generic vs truth: ray angle RMS (rad)", out["exact"][3]),
                  ("E1 generic vs truth: max centre error (% scene)", out["exact"][4]),
                  ("E1 generic vs plane-based: largest table entry",
                   max(max(r[1:]) for r in ex_rows))]
    sec.notes.append("Thesis figures are from real images (noise and detection error of a "
                     "real rig); ours scale with the chosen σ — the comparison is of metric and "
                     "order of magnitude, not of the exact values.")
    sec.notes.append("Noise-free, the generic side is exact to ~1e-13; the generic-vs-plane-based "
                     "entries stop at ~1e-7, the convergence of the plane-based baseline "
                     "(OpenCV start + reprojection BA with free distortion).")
    return sec
