"""Model selection: does `compare_models` recommend the true kind of camera?

For each simulator camera type, N random seeds of a dense (per-pixel) scene with
σ = 0.3 px noise are calibrated with the three generic models, cross-validated
(5 folds, ARCHITECTURE.md's protocol) and the recommended model's kind compared
with the camera's true kind. Prints a markdown table.

    python benchmarks/model_selection.py [--seeds 40] [--types pinhole,stereo,rig] [--grids 8]
"""
from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "core"))

from chain_scenes import dense_scene  # noqa: E402  (the tests' scene builder)

from core.calib.compare import GENERIC_MODELS, compare_models  # noqa: E402
from core.sim import camera_geometry, make_camera  # noqa: E402

DEFAULT_TYPES = ("pinhole", "fisheye", "parabolic", "hyperbolic", "stereo",
                 "spherical-axial", "rig", "hyperbolic-offaxis")


def run(types, seeds, grids, noise):
    """Print the table row by row (each camera type's row as soon as it is done)."""
    print(f"Generic model selection by cross-validation, {seeds} seeds, {grids} grids, "
          f"σ = {noise} px (dense per-pixel matches)\n")
    print("| camera | true kind | picked central | picked axial | picked noncentral | correct | s / seed |")
    print("|---|---|---|---|---|---|---|", flush=True)
    for ctype in types:
        truth = camera_geometry(make_camera(ctype))["kind"]
        picks, t0 = Counter(), time.perf_counter()
        for seed in range(seeds):
            ms, _ = dense_scene(ctype, K=grids, seed=seed, noise_px=noise)
            cmp = compare_models(ms, GENERIC_MODELS)
            picks[cmp.recommended.split("-", 1)[1] if cmp.recommended else "none"] += 1
        dt = (time.perf_counter() - t0) / seeds
        print(f"| {ctype} | {truth} | {picks['central']} | {picks['axial']} | "
              f"{picks['noncentral']} | {picks[truth] / seeds:.0%} | {dt:.1f} |", flush=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--grids", type=int, default=16)
    ap.add_argument("--noise", type=float, default=0.3)
    ap.add_argument("--types", default=",".join(DEFAULT_TYPES))
    a = ap.parse_args()
    run(a.types.split(","), a.seeds, a.grids, a.noise)
