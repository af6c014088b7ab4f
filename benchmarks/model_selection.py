"""Model selection: does `compare_models` recommend the true kind of camera?

For each simulator camera type, N random seeds of a dense (per-pixel) scene with
σ = 0.3 px noise are calibrated with the three generic models, cross-validated
(5 folds, ARCHITECTURE.md's protocol) and the recommended model's kind compared
with the camera's true kind. Seeds run in ``--jobs`` processes; each camera type's
row is printed as soon as it is done (markdown).

    python benchmarks/model_selection.py [--seeds 40] [--types pinhole,stereo,rig] [--grids 12]
                                         [--step-scale 1.0] [--jobs 2] [--log runs.jsonl]
"""
from __future__ import annotations

import argparse
import json
import os
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")     # before numpy is imported

from core.calib.compare import GENERIC_MODELS, compare_models  # noqa: E402
from core.sim import camera_geometry, make_camera  # noqa: E402
from core.sim.scenes import DENSE_SETUP, dense_scene  # noqa: E402

DEFAULT_TYPES = ("pinhole", "fisheye", "parabolic", "hyperbolic", "stereo",
                 "spherical-axial", "rig", "pushbroom", "hyperbolic-offaxis")


def pick(ctype, seed, grids, noise, step_scale, log=None):
    """(recommended kind or "none", seconds) for one seed; with ``log`` (a path) the
    models' RMS, cross-validation RMS and parameter counts are appended as a JSON line."""
    t0 = time.perf_counter()
    step = max(1, round(DENSE_SETUP[ctype][0] * step_scale))
    ms, _ = dense_scene(ctype, K=grids, seed=seed, noise_px=noise, step=step)
    cmp = compare_models(ms, GENERIC_MODELS, workers=1)    # the seeds run in parallel
    kind = cmp.recommended.split("-", 1)[1] if cmp.recommended else "none"
    if log:
        rows = {r["model"]: {k: r.get(k) for k in ("rms_px", "cv_rms_px", "cv_coverage",
                                                    "cv_failed_folds",
                                                    "cv_common_capped_rms_px",
                                                    "n_params", "n_observations",
                                                    "cv_unpredicted")}
                for r in cmp.rows}
        with open(log, "a") as f:
            f.write(json.dumps({"camera": ctype, "seed": seed, "picked": kind, "rows": rows,
                                "failed": cmp.failed}) + "\n")
    return kind, time.perf_counter() - t0


def run(types, seeds, grids, noise, step_scale, jobs, log=None):
    print(f"Generic model selection by cross-validation, {seeds} seeds, {grids} grids, "
          f"σ = {noise} px (dense per-pixel matches, pixel step × {step_scale})\n")
    print("| camera | true kind | picked central | picked axial | picked noncentral | failed | "
          "correct | s / seed |")
    print("|---|---|---|---|---|---|---|---|", flush=True)
    with ProcessPoolExecutor(jobs) as pool:
        for ctype in types:
            truth = camera_geometry(make_camera(ctype))["kind"]
            res = list(pool.map(pick, [ctype] * seeds, range(seeds), [grids] * seeds,
                                [noise] * seeds, [step_scale] * seeds, [log] * seeds))
            picks = Counter(k for k, _ in res)
            dt = sum(t for _, t in res) / seeds
            print(f"| {ctype} | {truth} | {picks['central']} | {picks['axial']} | "
                  f"{picks['noncentral']} | {picks['none']} | {picks[truth] / seeds:.0%} | "
                  f"{dt:.1f} |", flush=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--grids", type=int, default=12)
    ap.add_argument("--noise", type=float, default=0.3)
    ap.add_argument("--step-scale", type=float, default=1.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--types", default=",".join(DEFAULT_TYPES))
    ap.add_argument("--log", help="append each seed's per-model figures to this JSON-lines file")
    a = ap.parse_args()
    run(a.types.split(","), a.seeds, a.grids, a.noise, a.step_scale, a.jobs, a.log)
