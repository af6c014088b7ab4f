"""E5: the spherical catadioptric camera calibrated as axial (thesis §6.6.3): the linear
axial solver alone, then the complete axial pipeline (central start, docs/algorithms.md §5.6)."""
from __future__ import annotations

import numpy as np

from core.calib import axial_planar, build_pixel_table
from core.calib.chain import calibrate_generic, overlap_matrix
from core.sim.scenes import errors as chain_errors

from .chain import CHAIN_K, CHAIN_STEP, ChainScene, chain_scene
from .common import PITCH, SIGMA, Section


def e5_run(sc: ChainScene):
    """Axial linear alone on the best-overlapping triple, then the complete axial pipeline."""
    grids = [(iid, *sc.ms[iid].active()) for iid in sc.ms.ids()]
    table = build_pixel_table(grids, mode="exact")
    ov = overlap_matrix(table.seen)
    np.fill_diagonal(ov, 0)
    i, j = np.unravel_index(np.argmax(ov), ov.shape)
    score = np.minimum(ov[i], ov[j]).astype(float)
    score[[i, j]] = -1
    trip = [int(i), int(j), int(np.argmax(score))]
    ps = table.common(trip)
    try:
        lin = axial_planar(*table.Q[trip][:, ps])
        sv = lin.singular_values / lin.singular_values[0]
        lin_txt = f"nullity {lin.nullity}, s_min/s_next {sv[-1] / sv[-2]:.2g} ({len(ps)} px)"
    except ValueError as e:
        lin_txt = f"refused ({len(ps)} px): {str(e)[:70]}"
    try:
        cal = calibrate_generic(sc.ms, "axial", image_size=tuple(sc.cam.image_size), robust=False)
    except ValueError as e:
        return dict(lin=lin_txt, fail=str(e)[:90])
    err = chain_errors(cal, sc.ms, sc.truth)
    mdl = cal.model
    ref = sc.ms.ids().index(cal.image_ids[0])
    R0 = sc.truth["R"][ref]
    true_dir = R0.T @ sc.cam.axis_dir
    ad = np.asarray(mdl.axis_dir, float)
    ax_err = float(np.arccos(min(1.0, abs(ad @ true_dir))))
    lam = (mdl.origins - mdl.axis_point) @ ad
    return dict(lin=lin_txt, pipeline=cal.info.get("pipeline", ""), ax=ax_err,
                seg=float(np.ptp(lam)) / sc.scene * 100,
                ang=float(np.radians(np.sqrt(np.mean(err["angle"] ** 2)))),
                rms=cal.ray_point_rms() / sc.scene * 100, n=len(cal.image_ids),
                rays=cal.info["n_rays"])


def e5(quick=False, sigma=SIGMA, cache=None) -> Section:
    sec = Section("E5", "Spherical catadioptric camera, axial (thesis §6.6.3)",
                  "simulator `spherical` (axial: sphere r = 1, pinhole 3 radii away, 10° off the "
                  f"cap axis), {CHAIN_K[quick]} grids over the field as in E6, per-pixel matches, "
                  "σ = 0, 0.1 % and 1 % pitch; (1) `axial_planar` alone on the best-overlapping "
                  "triple; (2) `calibrate_generic(…, \"axial\")`, which detects the "
                  "ill-conditioning and runs the algorithms.md §5.6 pipeline (central start, "
                  "central chaining, axis fit to the freed rays, axial BA).")
    rows = []
    for s in (0.0, 0.1 * sigma, sigma):
        sc = None
        if cache and s == sigma:
            sc = cache.get("scenes", {}).get("spherical")
        if sc is None:
            sc = chain_scene("spherical", CHAIN_K[quick], 0, CHAIN_STEP[quick], s)
        r = e5_run(sc)
        if "fail" in r:
            rows.append([s / PITCH, r["lin"], f"failed: {r['fail']}"] + ["—"] * 5)
            continue
        rows.append([s / PITCH, r["lin"], r["pipeline"], r["seg"], r["ax"], r["ang"], r["rms"],
                     f"{r['n']} / {r['rays']}"])
        if s == 0:
            sec.exact += [("E5 noise-free: axis direction error (rad)", r["ax"]),
                          ("E5 noise-free: ray angle RMS (rad)", r["ang"])]
    sec.tables.append(("", ["σ (pitch)", "axial linear alone (3 grids)", "pipeline chosen",
                            "axis-point segment (% scene)", "axis direction err (rad)",
                            "ray angle RMS (rad)", "ray–point RMS (% scene)", "grids / rays"],
                       rows))
    sec.notes.append("Thesis (qualitative): the axis points concentrate in a small segment, the "
                     "camera is close to central and the axial algorithm alone is not robust; "
                     "central initialisation, pose chaining and axial BA are used instead.")
    return sec
