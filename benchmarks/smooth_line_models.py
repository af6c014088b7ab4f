"""The smooth line models (spline-axial, spline-noncentral; core.calib.spline_axial).

1. Simulator: the axial and non-central cameras of core.sim, 14 training + 6 held-out
   chessboards, noise-free and at σ 0.3 px: in-sample and held-out RMS (each held-out
   board posed with the model frozen), the true camera at the true poses as the
   reference (the noise floor), and the distances and angles of the fitted rays to the
   true ones at the working depths (:func:`ray_to_truth`); a stereo pair (or rig) seen
   as one camera gets one field per image region, found from the data
   (:mod:`core.calib.image_regions`; column "regions"), and each held-out corner is
   scored to its image nearest the observed pixel. Time: CPU seconds.
2. With ``--lines``, the real sets of ../shared/data: compare_models over the two line
   models (5-fold CV): RMS, CV RMS, coverage, failed folds, boards posed.

    python benchmarks/smooth_line_models.py [--line-sim spherical:axial,...] [--seeds 1,2,3]
        [--noise 0,0.3] [--lines] [--sets a,b]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks.real_data import DATA, SETS
from core.calib.compare import compare_models, pose_with_frozen_model
from core.calib.spline_axial import calibrate_spline_lines
from core.errors import RaycalError
from core.sfm.pose import refine_pose_rays
from core.sim import make_camera, observe_sparse, planar_grid, random_poses
from core.targets import detect_images, parse_target
from core.targets.imageio import IMAGE_SUFFIXES

LINE_MODELS = ("spline-axial", "spline-noncentral")
LINE_SIMS = "spherical:axial,pushbroom:axial,stereo:axial,hyperbolic-offaxis:noncentral"


def held_out_rms(model, ms, test) -> float:
    """RMS (px) of the held-out boards' error lengths, each board posed with the model
    frozen, each corner's error to its image nearest the observed pixel (a stereo
    pair images a point twice: `CameraModel.project_observed`), an
    unpredicted corner at 1000 px."""
    e = []
    for i in test:
        px, X = ms[i].active()
        R, t = pose_with_frozen_model(model, px, X)
        e.append(np.linalg.norm(model.project_observed(X @ R.T + t, px) - px, axis=1))
    e = np.concatenate(e)
    return float(np.sqrt(np.mean(np.where(np.isfinite(e), e, 1e3) ** 2)))


def real_matches(name: str):
    """Raycal's detections of the real set ``name`` (its board from benchmarks/real_data.py)."""
    folder = DATA / name / "images"
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    return detect_images(paths, parse_target(SETS[name]))


def line_real_rows(name: str) -> list[str]:
    """Section 4 on a real set: compare_models over the line models (5-fold CV)."""
    ms = real_matches(name)
    cmp = compare_models(ms, LINE_MODELS)
    n = len(ms.accepted())
    out = [f"| {name} | {m} | failed: {why} ||||||" for m, why in cmp.failed.items()]
    for r in cmp.rows:
        posed = len(cmp.calibrations[r["model"]].image_ids)
        out.append(f"| {name} | {r['model']} | {r['rms_px']:.3f} | {r['cv_rms_px']:.3f} | "
                   f"{r.get('cv_coverage', float('nan')):.1%} | {r.get('cv_failed_folds', '')} | "
                   f"{posed}/{n} | {r['params']['knots']} {r['params'].get('start')} |")
    return out


def ray_to_truth(model, truth, pixels, depths=(10.0, 25.0), angles: bool = False):
    """(M,) distances (target units) from the true rays' points at ``depths`` along the
    rays of ``pixels`` (M, 2) to the model's rays of the same pixels, after the rigid
    motion (or, for a mirror's reflected image fitted with planar boards, the motion
    and reflection) that best aligns them: the model's frame is its own. With
    ``angles`` also the (M',) angles (mrad) between the aligned true and the model's
    directions (M' the pixels where both have rays)."""
    o0, d0 = truth.unproject(pixels)
    o1, d1 = model.unproject(pixels)
    ok = np.isfinite(o0).all(1) & np.isfinite(d0).all(1) & np.isfinite(o1).all(1) & np.isfinite(d1).all(1)
    o, d = np.tile(o1[ok], (len(depths), 1)), np.tile(d1[ok], (len(depths), 1))
    best = None
    for S in (np.eye(3), np.diag([1.0, 1.0, -1.0])):
        X = np.concatenate([(o0[ok] + z * d0[ok]) @ S for z in depths])
        U, _, Vt = np.linalg.svd((d0[ok] @ S).T @ d1[ok])      # start: the rotation of the
        R = Vt.T @ np.diag([1, 1, np.linalg.det(Vt.T @ U.T)]) @ U.T   # directions, then the
        P = np.eye(3) - d[:, :, None] * d[:, None, :]           # translation, linear
        t = np.linalg.solve(P.sum(0), -np.einsum("nij,nj->i", P, X @ R.T - o))
        R, t, _ = refine_pose_rays(R, t, o, d, X)
        Y = X @ R.T + t - o
        dist = np.linalg.norm(Y - (Y * d).sum(1, keepdims=True) * d, axis=1)
        if best is None or np.median(best[0]) > np.median(dist):
            d0r = d0[ok] @ S @ R.T
            ang = 1e3 * np.arctan2(np.linalg.norm(np.cross(d0r, d1[ok]), axis=1),
                                   (d0r * d1[ok]).sum(1))
            best = (dist, ang)
    return best if angles else best[0]


def true_held_out(cam, scene, test) -> float:
    """RMS (px) of the held-out boards' error lengths under the true camera at their true
    poses: the noise floor (a camera imaging a point several times, a stereo pair: the
    image nearest the observed pixel)."""
    ids = list(scene.image_ids())
    e = []
    for i in test:
        px, X = scene.matches[i].active()
        k = ids.index(i)
        P = X @ scene.R[k].T + scene.t[k]
        q = cam.project_all(P) if hasattr(cam, "project_all") else cam.project(P)[:, None]
        e.append(np.nanmin(np.linalg.norm(q - px[:, None], axis=2), axis=1))
    return float(np.sqrt(np.mean(np.concatenate(e) ** 2)))


def line_sim_row(camera: str, kind: str, noise: float, seed: int = 1) -> str:
    """One row of section 1: 14 training + 6 held-out chessboards of ``camera`` (and
    the simulator's ``seed``)."""
    cam = make_camera(camera, image_size=(640, 480), seed=seed)
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(cam, pts, 20, seed=seed)
    sc = observe_sparse(cam, ids, pts, R, t, noise_px=noise, seed=seed)
    ms = sc.matches
    test = sorted(im.image_id for im in ms.accepted())[14:]
    t0 = time.process_time()
    try:
        cal = calibrate_spline_lines(ms, kind, exclude=test)
    except RaycalError as e:
        return (f"| {camera} | spline-{kind} | {noise:g} | {seed} | "
                f"failed: {str(e).splitlines()[0]} |||||||||")
    dt = time.process_time() - t0
    a, b = held_out_rms(cal.model, ms, test), true_held_out(cam, sc, test)
    dist, ang = ray_to_truth(cal.model, cam, np.concatenate([ms[i].active()[0] for i in ms.ids()]),
                             angles=True)
    return (f"| {camera} | spline-{kind} | {noise:g} | {seed} | {cal.record.start} | "
            f"{cal.model.knots[0]}×{cal.model.knots[1]}, {cal.record.smoothness:g} | "
            f"{cal.rms_px():.4f} | {a:.3f} | "
            f"{b:.3f} | {f'{a / b:.3f}' if b > 0 else '–'} | {np.median(dist):.2e} | "
            f"{dist.max():.2e} | {np.median(ang):.3f} | {np.max(ang):.2f} | {dt:.0f} | {len(cal.model.rects)} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--line-sim", default=LINE_SIMS)
    ap.add_argument("--seeds", default="1", help="simulator seeds, e.g. 1,2,3")
    ap.add_argument("--noise", default="0,0.3", help="corner noise σ px, e.g. 0.3")
    ap.add_argument("--lines", action="store_true", help="the line models on the real sets")
    a = ap.parse_args()
    print("## smooth line models, simulator: 14 training + 6 held-out boards\n")
    print("| camera | model | σ px | seed | start | knots, smoothness | RMS px | held-out px | "
          "truth held-out px | ratio | ray–truth median | max | angle median mrad | max | "
          "CPU s | regions |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for item in filter(None, a.line_sim.split(",")):
        camera, kind = item.split(":")
        for noise in map(float, a.noise.split(",")):
            for seed in map(int, a.seeds.split(",")):
                print(line_sim_row(camera, kind, noise, seed), flush=True)
    if a.lines:
        print("\n## smooth line models, real sets (5-fold CV)\n\n| set | model | RMS px | CV RMS px | "
              "coverage | failed folds | boards posed | knots, start |\n|---|---|---|---|---|---|---|---|")
        for name in a.sets.split(","):
            print("\n".join(line_real_rows(name)), flush=True)


if __name__ == "__main__":
    main()
