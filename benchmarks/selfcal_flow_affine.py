"""Robustness of the affine self-calibration from translations only (issue #15,
core.selfcal.flow_affine) to matching noise: exact flow curves (core.sim.flow_truth
.affine_flows, two rounds) with Gaussian noise σ px on every curve pixel and FOE, 640×480
pinhole / fisheye / parabolic cameras, 4 translations (the thesis's quadrangle) and 5 (a
fifth towards a diagonal point); ray-angle errors after the best 3×3 transform (the
affine ambiguity, flow_truth.ray_errors), pooled per seed. Prints a markdown table:
per (camera, translations, σ) the median over seeds of the per-seed median, RMS and max,
the worst per-seed RMS and the refusals.

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/selfcal_flow_affine.py [--seeds 8]
        [--noise 0.1 0.3 1]
"""
from __future__ import annotations

import argparse

import numpy as np

from core.errors import RaycalError
from core.geometry import unit
from core.selfcal.flow_affine import solve_affine
from core.sim import make_camera
from core.sim.flow_truth import affine_flows, ray_errors

SIZE = (640, 480)
TS = unit(np.array([[0.1, 0.05, 1], [0.5, 0.1, 1], [-0.2, 0.4, 1], [0.05, -0.35, 1]]))
CAMERAS = ("pinhole", "fisheye", "parabolic")


def directions(n: int) -> np.ndarray:
    """The 4 translation directions, and for n = 5 a fifth towards the diagonal point
    (t₁ × t₂) × (t₃ × t₄)."""
    if n == 4:
        return TS
    y = unit(np.cross(np.cross(TS[0], TS[1]), np.cross(TS[2], TS[3])))
    return np.vstack([TS, y if y[2] > 0 else -y])


def run(kind: str, n: int, sigma: float, seed: int) -> tuple[float, float, float, int] | str:
    """(median °, RMS °, max °, rays) of one seed (camera perturbation and noise), or the
    refusal."""
    cam = make_camera(kind, SIZE, seed)
    flows = affine_flows(cam, directions(n), passes=2, noise_px=sigma, seed=seed)
    try:
        res = solve_affine(flows)
    except RaycalError as e:
        return str(e)
    err = np.degrees(ray_errors(cam, res.pixels, res.directions, "affine"))
    err = err[np.isfinite(err)]
    return float(np.median(err)), float(np.sqrt(np.mean(err ** 2))), float(err.max()), len(err)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--noise", type=float, nargs="+", default=[0.1, 0.3, 1.0])
    args = ap.parse_args()
    print("| camera | translations | σ px | rays | median ° | RMS ° | max ° | worst RMS ° | refused |")
    print("|---|---|---|---|---|---|---|---|---|")
    for kind in CAMERAS:
        for n in (4, 5):
            for s in args.noise:
                rows = [run(kind, n, s, seed) for seed in range(args.seeds)]
                ok = np.array([r for r in rows if not isinstance(r, str)]).reshape(-1, 4)
                refused = len(rows) - len(ok)
                if not len(ok):
                    print(f"| {kind} | {n} | {s:g} | | | | | | {refused} |", flush=True)
                    continue
                med = np.median(ok, axis=0)
                print(f"| {kind} | {n} | {s:g} | {med[3]:.0f} | {med[0]:.3f} | {med[1]:.3f} | {med[2]:.2f} | "
                      f"{ok[:, 1].max():.2f} | {refused} |", flush=True)


if __name__ == "__main__":
    main()
