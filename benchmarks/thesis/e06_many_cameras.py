"""E6: complete calibration of many cameras, central and non-central (thesis §7.5,
Table 7.3)."""
from __future__ import annotations

import numpy as np

from core.sim.scenes import errors as chain_errors

from .chain import chain_scenes, run_chain
from .common import PITCH, SIGMA, Section


THESIS_E6 = [("Pinhole", "C", 3, 217, 651, 0.04), ("Fisheye", "C", 23, 508, 2314, 0.12),
             ("Fisheye", "NC", 23, 342, 1712, 0.10), ("Spherical catadioptric", "C", 24, 380,
                                                       1441, 2.94),
             ("Spherical catadioptric", "NC", 24, 447, 1726, 0.37),
             ("Hyperbolic catadioptric", "C", 24, 293, 1020, 0.40),
             ("Hyperbolic catadioptric", "NC", 24, 190, 821, 0.34),
             ("Multi-camera rig", "NC", 3, 1156, 3468, 0.69), ("Eye + pinhole (?)", "C", 3, 29,
                                                              57, 0.98)]


SIM_OF = {"Pinhole": "pinhole", "Fisheye": "fisheye", "Spherical catadioptric": "spherical",
          "Hyperbolic catadioptric": "hyperbolic-offaxis", "Multi-camera rig": "rig"}


def e6(quick=False, sigma=SIGMA, cache=None) -> Section:
    scenes = chain_scenes(quick, sigma) if cache is None else cache["scenes"]
    K = len(scenes["fisheye"].ms.ids())
    sec = Section("E6", "Complete calibration of many cameras (thesis §7.5, Table 7.3)",
                  f"per-pixel matches of 10×10-unit grids on a lattice, σ = {sigma / PITCH:.1%} "
                  f"pitch; pinhole and rig: 3 grids; fisheye (200°), spherical mirror (r = 1, "
                  f"pinhole 3 units away) and hyperbolic mirror with the pinhole slightly off "
                  f"the focus: {K} grids spread over the whole field, each overlapping its "
                  "neighbours, chained; "
                  "`calibrate_generic` (linear start, pose chaining, ray–point and "
                  "reprojection-weighted BA; robust=False, as no outliers are planted); "
                  "RMS = ray–point RMS after BA, % scene.")
    rows, cals = [], {}
    for name, kind, im, rays, pts, rms in THESIS_E6:
        typ = SIM_OF.get(name)
        if typ is None:
            rows.append([name, kind, im, "—", rays, "—", pts, "—", rms, "not simulated", ""])
            continue
        sc = scenes[typ]
        cal, msg, secs = run_chain(sc, "central" if kind == "C" else "noncentral")
        cals[(typ, kind)] = cal
        if cal is None:
            rows.append([name, kind, im, len(sc.ms.ids()), rays, "—", pts, "—", rms, "—",
                         msg])
            continue
        err = chain_errors(cal, sc.ms, sc.truth)
        rows.append([name, kind, im, len(cal.image_ids), rays, cal.info["n_rays"], pts,
                     cal.n_observations(), rms, cal.ray_point_rms() / sc.scene * 100,
                     f"{cal.info.get('pipeline', '')}; ray angle err median "
                     f"{np.median(err['angle']):.2g}°, RMS "
                     f"{np.sqrt(np.mean(err['angle'] ** 2)):.2g}°; "
                     f"{secs:.0f} s"])
    sec.tables.append(("", ["camera", "model", "images thesis", "images ours", "rays thesis",
                            "rays ours", "points thesis", "points ours", "RMS thesis (% scene)",
                            "RMS ours (% scene)", "ours: pipeline, ray angle error, time"], rows))
    cal_r, msg, _ = run_chain(scenes["fisheye"], "noncentral", robust=True)
    if cal_r is None:
        sec.notes.append(f"Fisheye NC with robust=True: {msg}")
    else:
        sec.notes.append(f"Fisheye NC with robust=True (outlier rejection on, no outliers "
                         f"planted): {cal_r.n_outliers()} of "
                         f"{cal_r.n_outliers() + cal_r.n_observations()} observations flagged "
                         "— hence robust=False above.")
    sec.notes += ["Expected pattern (thesis): C ≈ NC for the fisheye and the near-focus "
                  "hyperbolic mirror, C ≫ NC for the spherical mirror.",
                  "NC always has the lower residual (it can overfit, docs/algorithms.md §5.7); "
                  "its ray "
                  "directions are worse where a pixel's points lie close together (see the "
                  "ray angle errors and E7).",
                  "The eye + pinhole set-up has no simulator analogue."]
    if cache is not None:
        cache["cals"] = cals
    return sec
