"""Generic self-calibration from flow curves (docs/algorithms.md §8, experiment E9; thesis
ch. 9): prints markdown tables.

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/selfcal.py [--quick] [--seeds N]
        [--images | --only-images]

1. Metric algorithm (two rotations, axes 20° apart, + one translation) on exact flow
   curves (core.sim.flow_truth) with Gaussian pixel noise σ = 0…1 px on every curve pixel
   and centre pixel, per camera type: ray-angle errors after the best global rotation
   (RMS / median / max, degrees) and the error of α. Θ comes from the (exact) hop counts.
2. Affine algorithm from exactly four translations (the thesis's; the cycles of step 3
   of core.selfcal.flow_affine start the growth), two rounds of flow curves:
   ray-angle errors after the best 3×3 transform, against σ.
3. E9 analogue: a pinhole with and without division distortion and an equidistant
   fisheye, inter-axis angles 10–30°, σ = 0 and 0.3 px: ray RMS after the best rotation,
   errors in α, Θ₁, Θ₂ (Θ₂ from the crossings' rays when rotation 2 has no closed curve);
   the thesis's result beside it (qualitative only).

4. End to end from rendered images (``--images``): core.sim.textured renders the two
   rotations and the translation of a textured room through a simulated fisheye;
   core.selfcal.flow builds the flow curves (DIS matches, hop chains, closed curves, Θ,
   centre pixels); self_calibrate_flow; ray errors against the true camera.
5. Semi-real check (``--images``): one real image of ros_fisheye_mono_8x6 and its grid
   calibration (OpenCV-style fisheye on the chessboard corners of all 24 images), halved;
   pure rotations re-rendered through the calibrated model (exact) and a translation
   in front of a plane (core.sim.textured's rotation_resample /
   plane_translation_resample); self-calibrated from those images only; the ray-angle
   difference to the grid calibration after the best rotation.

Every number of 1–3 is a mean over ``--seeds`` noise draws (and camera perturbations).
"""
from __future__ import annotations

import argparse
import glob
import math
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from core.errors import RaycalError
from core.geometry import unit
from core.models import DivisionModel
from core.selfcal import self_calibrate_flow
from core.sim import make_camera
from core.sim.flow_truth import affine_flows, metric_flows, ray_errors

SIZE = (640, 480)
DATA = str(Path(__file__).resolve().parents[2] / "shared" / "data")
REAL_SET = "ros_fisheye_mono_8x6"
NOISE = (0.0, 0.1, 0.3, 0.5, 1.0)
#: name → (camera factory(seed), largest cone about axis 1, degrees)
CAMERAS = {
    "pinhole": (lambda s: make_camera("pinhole", SIZE, s, fov_deg=90, k1=0.0, k2=0.0), 34),
    "pinhole + Brown": (lambda s: make_camera("pinhole", SIZE, s, fov_deg=90), 34),
    "fisheye 200°": (lambda s: make_camera("fisheye", SIZE, s), 70),
    "parabolic 220°": (lambda s: make_camera("parabolic", SIZE, s), 70),
    "hyperbolic 220°": (lambda s: make_camera("hyperbolic", SIZE, s), 70),
}
E9_CAMERAS = {
    "pinhole": (lambda s: make_camera("pinhole", SIZE, s, fov_deg=100, k1=0.0, k2=0.0), 40),
    "pinhole + division": (lambda s: DivisionModel(cx=319.5, cy=239.5, f=280.0, xi_d=-1.2e-6,
                                                   image_size=SIZE), 40),
    "equidistant fisheye": (lambda s: make_camera("fisheye", SIZE, s, k1=0.0), 70),
}
TS = unit(np.array([[0.1, 0.05, 1], [0.5, 0.1, 1], [-0.2, 0.4, 1], [0.05, -0.35, 1]]))


def _deg(x) -> float:
    return float(np.degrees(x))


def _stats(err: np.ndarray) -> tuple[float, float, float]:
    """(RMS, median, max) degrees over the pixels the true camera images."""
    return _deg(np.sqrt(np.nanmean(err ** 2))), _deg(np.nanmedian(err)), _deg(np.nanmax(err))


def metric_run(cam, cone: float, alpha: float, noise: float, seed: int) -> dict:
    """One metric self-calibration: ray errors (deg), α, Θ errors (deg), rays, seconds."""
    (r1, r2, tr), a1, a2 = metric_flows(cam, alpha, max_cone=math.radians(cone), noise_px=noise,
                                         seed=seed)
    r1 = type(r1)(r1.name, r1.kind, r1.curves, r1.centre, None)      # Θ from the hop counts
    r2 = type(r2)(r2.name, r2.kind, r2.curves, r2.centre, None)
    t0 = time.perf_counter()
    res = self_calibrate_flow([r1, r2, tr], cam.image_size)
    sec = time.perf_counter() - t0
    err = ray_errors(cam, res.pixels, res.directions)
    true_alpha = math.acos(float(np.clip(a1 @ a2, -1, 1)))
    th2 = res.thetas["rot2"]
    return {"stats": _stats(err), "alpha": _deg(abs(res.alpha - true_alpha)),
            "theta1": _deg(abs(res.thetas["rot1"] - math.radians(4))),
            "theta2": math.nan if th2 is None else _deg(abs(th2 - math.radians(5))),
            "rays": int(np.isfinite(err).sum()), "sec": sec}


def _mean_runs(runs: list[dict]) -> dict:
    out = {k: float(np.mean([r[k] for r in runs])) for k in ("alpha", "theta1", "theta2", "rays", "sec")}
    out["stats"] = tuple(np.mean([r["stats"] for r in runs], axis=0))
    return out


def _runs(make, cone, alpha, noise, seeds) -> dict | str:
    try:
        return _mean_runs([metric_run(make(s), cone, alpha, noise, s) for s in range(seeds)])
    except RaycalError as e:
        return f"refused: {e}"


def table_metric(seeds: int, noises) -> None:
    print("## 1. Metric algorithm (two rotations 20° apart + one translation) against pixel noise\n")
    print("| camera | σ px | rays | RMS ° | median ° | max ° | α error ° | time s |")
    print("|---|---|---|---|---|---|---|---|")
    for name, (make, cone) in CAMERAS.items():
        for s in noises:
            r = _runs(make, cone, math.radians(20), s, seeds)
            if isinstance(r, str):
                print(f"| {name} | {s} | {r} | | | | | |")
                continue
            rms, med, mx = r["stats"]
            print(f"| {name} | {s} | {r['rays']:.0f} | {rms:.2g} | {med:.2g} | {mx:.2g} | "
                  f"{r['alpha']:.2g} | {r['sec']:.1f} |")
    print()


def table_affine(seeds: int, noises) -> None:
    print("## 2. Affine algorithm (4 translations) against pixel noise, after the best 3×3 transform\n")
    print("| camera | σ px | rays | RMS ° | median ° | max ° | time s |")
    print("|---|---|---|---|---|---|---|")
    for name in ("fisheye 200°", "parabolic 220°"):
        make = CAMERAS[name][0]
        for s in noises:
            rows = []
            for seed in range(seeds):
                cam = make(seed)
                flows = affine_flows(cam, TS, passes=2, noise_px=s, seed=seed)
                t0 = time.perf_counter()
                try:
                    res = self_calibrate_flow(flows, cam.image_size)
                except RaycalError as e:
                    rows = f"refused: {e}"
                    break
                err = ray_errors(cam, res.pixels, res.directions, "affine")
                rows.append((*_stats(err), np.isfinite(err).sum(), time.perf_counter() - t0))
            if isinstance(rows, str):
                print(f"| {name} | {s} | {rows} | | | | |")
                continue
            m = np.mean(rows, axis=0)
            print(f"| {name} | {s} | {m[3]:.0f} | {m[0]:.2g} | {m[1]:.2g} | {m[2]:.2g} | {m[4]:.1f} |")
    print()


def table_e9(seeds: int, noises) -> None:
    print("## 3. E9: self-calibration from two rotations and a translation (thesis §9.6)\n")
    print("| camera | α ° | σ px | rays | ray RMS ° | α error ° | Θ₁ error ° | Θ₂ error ° |")
    print("|---|---|---|---|---|---|---|---|")
    for name, (make, cone) in E9_CAMERAS.items():
        for a in (10, 20, 30):
            for s in noises:
                r = _runs(make, cone, math.radians(a), s, seeds)
                if isinstance(r, str):
                    print(f"| {name} | {a} | {s} | {r} | | | | |")
                    continue
                print(f"| {name} | {a} | {s} | {r['rays']:.0f} | {r['stats'][0]:.2g} | "
                      f"{r['alpha']:.2g} | {r['theta1']:.2g} | {r['theta2']:.2g} |")
    print()
    print("| | thesis (§9.6) | here |")
    print("|---|---|---|")
    print("| cameras | simulated pinhole with/without radial distortion viewing a random surface; "
          "real Nikon FC-E8 fisheye (183°) | pinhole, pinhole + division distortion, equidistant "
          "fisheye; exact flow curves with pixel noise |")
    print("| flow curves | from matches, ellipses fitted | hop chains and sampled curves, "
          "quintic splines, crossings by Newton |")
    print("| validation | visual only (perspective synthesis looked right); artifacts blamed on "
          "imprecise rotations | ray angles after the best rotation, α and Θ against the truth |")
    print("| result | qualitatively correct | exact without noise (≤ 1e-6 rad); see the table "
          "with noise |")
    print()


def _axes(alpha: float):
    """Axis 1, axis 2 (α apart about z) and a translation orthogonal to axis 1, as in
    core.sim.flow_truth.metric_flows."""
    a1 = unit(np.array([math.sin(-alpha / 2), 0.02, math.cos(alpha / 2)]))
    a2 = unit(np.array([math.sin(alpha / 2), 0.0, math.cos(alpha / 2)]))
    return a1, a2, unit(np.cross(a1, (0.0, 1.0, 0.0)))


def _flows_from_images(frames: dict, step: float):
    from core.selfcal.flow import motion_flows
    return motion_flows([(imgs, "rotation" if name.startswith("rot") else "translation", name)
                         for name, imgs in frames.items()], step=step)


def _image_row(label: str, cam, frames: dict, step: float) -> None:
    t0 = time.perf_counter()
    try:
        flows = _flows_from_images(frames, step)
        t1 = time.perf_counter()
        res = self_calibrate_flow(flows, cam.image_size)
    except RaycalError as e:
        print(f"| {label} | refused: {e} | | | | | |")
        return
    err = ray_errors(cam, res.pixels, res.directions)
    rms, med, mx = _stats(err)
    th = ", ".join(f"{k} {np.degrees(v):.3f}°" for k, v in res.thetas.items() if v is not None)
    print(f"| {label} | {np.isfinite(err).sum()} | {rms:.2g} | {med:.2g} | {mx:.2g} | α {np.degrees(res.alpha):.2f}°, "
          f"Θ {th} | {t1 - t0:.0f} + {time.perf_counter() - t1:.0f} |")
    if res.warnings:
        print(f"|  | warnings: {'; '.join(res.warnings)} | | | | | |")


def table_images() -> None:
    from core.sim.textured import Motion, TexturedScene, render_sequence
    print("## 4. End to end from rendered images (textured room, DIS flow curves)\n")
    print("Errors in degrees against the true camera; α true 20°, Θ true 4° and 5°; time: flow "
          "curves + solver, s.\n")
    print("| camera | rays | RMS ° | median ° | max ° | α, Θ | time s |")
    print("|---|---|---|---|---|---|---|")
    cam = make_camera("fisheye", (320, 240), 0)
    a1, a2, t = _axes(math.radians(20))
    scene = TexturedScene(seed=1)
    motions = {"rot1": Motion.rotation(a1, math.radians(4)), "rot2": Motion.rotation(a2, math.radians(5)),
               "trans": Motion.translation(t, 0.03)}
    frames = {k: render_sequence(cam, scene, m, 5).images for k, m in motions.items()}
    _image_row("fisheye 200°, 320×240", cam, frames, 16.0)
    print()


def _half(model):
    """The grid-calibrated fisheye at half resolution (pixel centres: (c + ½) / 2 − ½)."""
    w, h = model.image_size
    return replace(model, fx=model.fx / 2, fy=model.fy / 2, cx=(model.cx + 0.5) / 2 - 0.5,
                   cy=(model.cy + 0.5) / 2 - 0.5, image_size=(w // 2, h // 2))


def table_semi_real() -> None:
    import cv2

    from core.calib.compare import calibrate
    from core.geometry import rotation_about
    from core.sim.textured import plane_translation_resample, rotation_resample
    from core.targets import detect_images, parse_target
    print(f"## 5. Semi-real check: {REAL_SET}\n")
    paths = sorted(glob.glob(os.path.join(DATA, REAL_SET, "images", "*")))
    if not paths:
        print(f"(data set not found under {DATA})\n")
        return
    grid = calibrate(detect_images(paths, parse_target("chessboard:8x6:1")), "fisheye")
    model = _half(grid.model)
    img = cv2.imread(paths[0], cv2.IMREAD_GRAYSCALE)
    img = cv2.resize(img, model.image_size, interpolation=cv2.INTER_AREA)
    a1, a2, t = _axes(math.radians(20))
    frames = {"rot1": [rotation_resample(model, img, rotation_about(a1, k * math.radians(4))) for k in range(5)],
              "rot2": [rotation_resample(model, img, rotation_about(a2, k * math.radians(5))) for k in range(5)],
              "trans": [plane_translation_resample(model, img, ((0.0, 0.0, 1.0), 3.0), k * 0.02 * t)
                        for k in range(5)]}
    print(f"Grid calibration (fisheye, 24 images) RMS {grid.rms_px():.3f} px; image {Path(paths[0]).name} "
          f"at {model.image_size[0]}×{model.image_size[1]}; rotations re-rendered through the model "
          "(α 20°, Θ 4° and 5°), a translation in front of the plane z = 3. Errors: ray-angle "
          "difference to the grid calibration after the best rotation.\n")
    print("| images | rays | RMS ° | median ° | max ° | α, Θ | time s |")
    print("|---|---|---|---|---|---|---|")
    _image_row(f"{REAL_SET}, one image", model, frames, 12.0)
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="σ = 0 and 0.5 px only")
    ap.add_argument("--seeds", type=int, default=2, help="noise draws per row (default 2)")
    ap.add_argument("--images", action="store_true", help="also 4–5: from images (slow: minutes)")
    ap.add_argument("--only-images", action="store_true", help="only 4–5")
    args = ap.parse_args()
    noises = (0.0, 0.5) if args.quick else NOISE
    t0 = time.perf_counter()
    if not args.only_images:
        table_metric(args.seeds, noises)
        table_affine(args.seeds, (0.0, 0.1) if args.quick else (0.0, 0.1, 0.3))
        table_e9(args.seeds, (0.0, 0.3))
    if args.images or args.only_images:
        table_images()
        table_semi_real()
    print(f"total {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
