"""The smooth central generic model (spline-central) against the parametric models.

1. Real sets of ../shared/data (chessboards, the boards of benchmarks/real_data.py):
   ``compare_models`` (5-fold leave-images-out CV, the protocol of core.calib.compare)
   over the parametric models and spline-central — RMS, CV RMS, coverage, knots, the
   chosen smoothness and the inner CV curve (knots → RMS, 0 = no correction) — and
   the goal of issue #13: spline CV RMS within 2 % of the best parametric one, ≥ 10 %
   lower on the catadioptric sets.
2. Simulator (core.sim cameras, 14 training + 6 held-out chessboards, σ 0.3 px): the
   held-out RMS of the spline and of the true family (each held-out board posed with the
   model frozen), and the spline's ray angle errors against the truth at every board
   corner (the calibrated area), after the best aligning rotation.
3. project speed: points/s of the spline and of the fisheye model in the same run.
4. The smooth line models (spline-axial, spline-noncentral, core.calib.spline_axial) on
   the simulator's axial and non-central cameras (same protocol as 2, the true camera
   itself as the reference, each held-out board at its true pose), noise-free and at
   σ 0.3 px: in-sample and held-out RMS and the distances of the fitted rays to the true
   ones at the working depths (:func:`ray_to_truth`); with ``--lines`` also on the real
   sets (compare_models over the two line models: RMS, CV RMS, coverage, failed folds).

    python benchmarks/smooth_models.py [--sets a,b] [--sim fisheye,pinhole] [--no-real]
                                       [--line-sim spherical:axial,...] [--lines]
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from benchmarks.real_data import DATA, SETS
DATA = Path(os.environ.get("RAYCAL_DATA", DATA))      # a worktree is not beside shared/
from core.calib.compare import PARAMETRIC_MODELS, compare_models, pose_with_frozen_model
from core.calib.parametric import calibrate_parametric
from core.calib.spline import calibrate_spline
from core.calib.spline_axial import calibrate_spline_lines
from core.sfm.pose import refine_pose_rays
from core.errors import RaycalError
from core.sim import make_camera, observe_sparse, planar_grid, random_poses
from core.targets import detect_images, parse_target
from core.targets.imageio import IMAGE_SUFFIXES

CATADIOPTRIC = ("ccalib_omnidir_catadioptric", "ocamcalib_kaidan_catadioptric",
                "ocamcalib_mei_catadioptric")
LINE_MODELS = ("spline-axial", "spline-noncentral")
LINE_SIMS = "spherical:axial,pushbroom:axial,stereo:axial,hyperbolic-offaxis:noncentral"
SIM_FAMILY = {"pinhole": "pinhole", "fisheye": "fisheye", "hyperbolic": "unified",
              "parabolic": "unified"}


def real_matches(name: str):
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


def real_set(name: str) -> tuple[list[dict], str]:
    """Rows of compare_models on one set and its goal line."""
    ms = real_matches(name)
    cmp = compare_models(ms, PARAMETRIC_MODELS + ("spline-central",))
    rows = {r["model"]: r for r in cmp.rows}
    par = [r for m, r in rows.items() if m in PARAMETRIC_MODELS and np.isfinite(r["cv_rms_px"])]
    best = min(par, key=lambda r: r["cv_rms_px"]) if par else None
    sp = rows.get("spline-central")
    if best is None or sp is None:
        return cmp.rows, f"| {name} | – | – | – | not measured ({cmp.failed}) |"
    ratio = sp["cv_rms_px"] / best["cv_rms_px"]
    goal = 0.90 if name in CATADIOPTRIC else 1.02
    return cmp.rows, (f"| {name} | {best['model']} {best['cv_rms_px']:.3f} | "
                      f"{sp['cv_rms_px']:.3f} | {ratio:.3f} | "
                      f"{'met' if ratio <= goal else 'NOT met'} (≤ {goal:.2f}) |")


def held_out_rms(model, ms, test) -> float:
    e = []
    for i in test:
        px, X = ms[i].active()
        R, t = pose_with_frozen_model(model, px, X)
        e.append(np.linalg.norm(model.project(X @ R.T + t) - px, axis=1))
    e = np.concatenate(e)
    return float(np.sqrt(np.mean(np.where(np.isfinite(e), e, 1e3) ** 2)))


def ray_angles(model, truth, pixels) -> np.ndarray:
    """Angles (mrad) between the model's and the true rays at ``pixels`` (N, 2) (the
    held-out boards' corners: the calibrated area), after the rotation that best aligns
    them (the camera frame is fixed only up to a rotation)."""
    d0, d1 = truth.unproject(pixels)[1], model.unproject(pixels)[1]
    ok = np.isfinite(d0).all(1) & np.isfinite(d1).all(1)
    U, _, Vt = np.linalg.svd(d1[ok].T @ d0[ok])
    Rot = U @ np.diag([1, 1, np.linalg.det(U @ Vt)]) @ Vt
    d1 = d1[ok] @ Rot
    return 1e3 * np.arctan2(np.linalg.norm(np.cross(d1, d0[ok]), axis=1), (d1 * d0[ok]).sum(1))


def sim_row(kind: str, seed: int = 1) -> str:
    cam = make_camera(kind, image_size=(640, 480), seed=seed)
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(cam, pts, 20, seed=seed)
    ms = observe_sparse(cam, ids, pts, R, t, noise_px=0.3, seed=seed).matches
    test = sorted(im.image_id for im in ms.accepted())[14:]
    sp = calibrate_spline(ms, exclude=test)
    true = calibrate_parametric(ms, SIM_FAMILY[kind], exclude=test)
    a, b = held_out_rms(sp.model, ms, test), held_out_rms(true.model, ms, test)
    ang = ray_angles(sp.model, cam, np.concatenate([ms[i].active()[0] for i in ms.ids()]))
    return (f"| {kind} | {sp.model.knots[0]}×{sp.model.knots[1]} | {sp.rms_px():.3f} | {a:.3f} | "
            f"{SIM_FAMILY[kind]} {b:.3f} | {a / b:.3f} | {np.median(ang):.3f} | "
            f"{np.percentile(ang, 95):.3f} | {ang.max():.3f} |")


def ray_to_truth(model, truth, pixels, depths=(10.0, 25.0)) -> np.ndarray:
    """(M,) distances (target units) from the true rays' points at ``depths`` along the
    rays of ``pixels`` (M, 2) to the model's rays of the same pixels, after the rigid
    motion (or, for a mirror's reflected image fitted with planar boards, the motion
    and reflection) that best aligns them: the model's frame is its own."""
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
        if best is None or np.median(dist) < np.median(best):
            best = dist
    return best


def true_held_out(cam, scene, test) -> float:
    """RMS (px) of the held-out boards' error lengths under the true camera at their true
    poses: the noise floor."""
    ids = list(scene.image_ids())
    e = []
    for i in test:
        px, X = scene.matches[i].active()
        k = ids.index(i)
        e.append(np.linalg.norm(cam.project(X @ scene.R[k].T + scene.t[k]) - px, axis=1))
    return float(np.sqrt(np.mean(np.concatenate(e) ** 2)))


def line_sim_row(camera: str, kind: str, noise: float, seed: int = 1) -> str:
    """One row of section 4: 14 training + 6 held-out chessboards of ``camera``."""
    cam = make_camera(camera, image_size=(640, 480), seed=seed)
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(cam, pts, 20, seed=seed)
    sc = observe_sparse(cam, ids, pts, R, t, noise_px=noise, seed=seed)
    ms = sc.matches
    test = sorted(im.image_id for im in ms.accepted())[14:]
    t0 = time.perf_counter()
    try:
        cal = calibrate_spline_lines(ms, kind, exclude=test)
    except RaycalError as e:
        return f"| {camera} | spline-{kind} | {noise:g} | failed: {str(e).splitlines()[0]} |||||||"
    dt = time.perf_counter() - t0
    a, b = held_out_rms(cal.model, ms, test), true_held_out(cam, sc, test)
    dist = ray_to_truth(cal.model, cam, np.concatenate([ms[i].active()[0] for i in ms.ids()]))
    return (f"| {camera} | spline-{kind} | {noise:g} | {cal.record.start} | "
            f"{cal.model.knots[0]}×{cal.model.knots[1]} | {cal.rms_px():.4f} | {a:.3f} | "
            f"{b:.3f} | {f'{a / b:.3f}' if b > 0 else '–'} | {np.median(dist):.2e} | "
            f"{dist.max():.2e} | {dt:.0f} |")


def speed() -> str:
    fish = make_camera("fisheye", image_size=(640, 480), seed=1)
    ids, pts = planar_grid(9, 6, 1.0)
    R, t = random_poses(fish, pts, 14, seed=1)
    ms = observe_sparse(fish, ids, pts, R, t, noise_px=0.3, seed=1).matches
    sp = calibrate_spline(ms, knots=13, smoothness=0.01).model
    w, h = fish.image_size
    rng = np.random.default_rng(0)
    P = fish.unproject(rng.uniform([0, 0], [w - 1, h - 1], (1_000_000, 2)))[1]
    P = P[np.isfinite(P).all(1)]
    out = []
    for name, m in (("fisheye", fish), ("spline-central", sp)):
        best = min(_timed(m.project, P) for _ in range(3))
        out.append((name, len(P) / best))
    return "\n".join(f"| {n} | {r / 1e6:.2f} M points/s | {r / out[0][1]:.2f} |" for n, r in out)


def _curve(curve: dict) -> str:
    """The inner CV curve, knots → RMS px (0: no correction, the parametric start)."""
    return "{" + ", ".join(f"{k}: {v:.3f}" for k, v in curve.items()) + "}"


def _timed(f, x) -> float:
    t0 = time.perf_counter()
    f(x)
    return time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--sim", default="fisheye,pinhole,hyperbolic")
    ap.add_argument("--no-real", action="store_true")
    ap.add_argument("--line-sim", default=LINE_SIMS)
    ap.add_argument("--lines", action="store_true", help="the line models on the real sets")
    ap.add_argument("--only-lines", action="store_true", help="section 4 alone")
    a = ap.parse_args()
    print("## smooth line models, simulator: 14 training + 6 held-out boards\n")
    print("| camera | model | σ px | start | knots | RMS px | held-out px | truth held-out px | "
          "ratio | ray–truth median | max | time s |\n|---|---|---|---|---|---|---|---|---|---|---|---|")
    for item in filter(None, a.line_sim.split(",")):
        camera, kind = item.split(":")
        for noise in (0.0, 0.3):
            print(line_sim_row(camera, kind, noise), flush=True)
    if a.lines:
        print("\n## smooth line models, real sets (5-fold CV)\n\n| set | model | RMS px | CV RMS px | "
              "coverage | failed folds | boards posed | knots, start |\n|---|---|---|---|---|---|---|---|")
        for name in a.sets.split(","):
            print("\n".join(line_real_rows(name)), flush=True)
    if a.only_lines:
        return
    print("## project speed (1 M points, best of 3)\n\n| model | rate | × fisheye |\n|---|---|---|")
    print(speed(), flush=True)
    print("\n## simulator, 14 training + 6 held-out boards, σ 0.3 px\n")
    print("| camera | knots | spline RMS px | spline held-out px | true family held-out px | "
          "ratio | angle median mrad | p95 | max |\n|---|---|---|---|---|---|---|---|---|")
    for kind in filter(None, a.sim.split(",")):
        print(sim_row(kind), flush=True)
    if a.no_real:
        return
    goals = []
    print("\n## real sets\n\n| set | model | RMS px | CV RMS px | coverage | failed folds | "
          "knots (CV curve) |\n|---|---|---|---|---|---|---|")
    for name in a.sets.split(","):
        rows, goal = real_set(name)
        goals.append(goal)
        for r in rows:
            knots = (f"{r['params']['knots']} smoothness {r['params'].get('smoothness')} "
                     f"{_curve(r['params']['knot_cv_curve'])}"
                     if r["model"] == "spline-central" else "")
            print(f"| {name} | {r['model']} | {r['rms_px']:.3f} | {r['cv_rms_px']:.3f} | "
                  f"{r.get('cv_coverage', float('nan')):.1%} | {r.get('cv_failed_folds', '')} | "
                  f"{knots} |", flush=True)
    print("\n| set | best parametric CV px | spline CV px | ratio | goal |\n|---|---|---|---|---|")
    print("\n".join(goals))


if __name__ == "__main__":
    main()
