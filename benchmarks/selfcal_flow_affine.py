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

Measured (8 seeds; per row: median over seeds of rays / median / RMS / max °, worst
per-seed RMS °), before (main at 48aeff5) → after (a point within the noise of two curves of
one translation keeps neither, the refit run to convergence, rays output only where their
curves cross at ≥ 30°; core.selfcal.flow_affine):

| camera | n | σ | before | after |
|---|---|---|---|---|
| pinhole | 4 | 0.1 | 630 / 0.002 / 0.004 / 0.03, 0.01 | 580 / 0.002 / 0.003 / 0.01, 0.00 |
| pinhole | 4 | 0.3 | 628 / 0.007 / 0.011 / 0.10, 0.02 | 578 / 0.006 / 0.009 / 0.04, 0.01 |
| pinhole | 4 | 1 | 590 / 0.031 / 0.078 / 0.63, 0.13 | 540 / 0.027 / 0.052 / 0.27, 0.12 |
| pinhole | 5 | 0.1 | 1275 / 0.002 / 0.005 / 0.07, 0.01 | 1150 / 0.002 / 0.003 / 0.01, 0.00 |
| pinhole | 5 | 0.3 | 1244 / 0.007 / 0.014 / 0.19, 0.02 | 1124 / 0.006 / 0.009 / 0.05, 0.01 |
| pinhole | 5 | 1 | 983 / 0.029 / 0.079 / 0.78, 0.12 | 912 / 0.026 / 0.048 / 0.32, 0.07 |
| fisheye | 4 | 0.1 | 772 / 0.030 / 0.072 / 0.55, 0.10 | 633 / 0.024 / 0.042 / 0.22, 0.05 |
| fisheye | 4 | 0.3 | 728 / 0.036 / 0.167 / 2.06, 0.40 | 620 / 0.030 / 0.064 / 0.47, 0.08 |
| fisheye | 4 | 1 | 449 / 0.511 / 2.315 / 15.38, 41.99 | 339 / 0.306 / 0.684 / 4.36, 1.29 |
| fisheye | 5 | 0.1 | 1818 / 0.036 / 0.098 / 1.00, 0.20 | 1368 / 0.031 / 0.050 / 0.38, 0.05 |
| fisheye | 5 | 0.3 | 1266 / 0.037 / 0.151 / 2.14, 0.21 | 1094 / 0.029 / 0.059 / 0.45, 0.08 |
| fisheye | 5 | 1 | 564 / 0.417 / 1.710 / 17.52, 2.11 | 488 / 0.259 / 0.571 / 3.56, 0.68 |
| parabolic | 4 | 0.1 | 862 / 0.019 / 0.041 / 0.22, 0.05 | 647 / 0.016 / 0.030 / 0.12, 0.04 |
| parabolic | 4 | 0.3 | 618 / 0.069 / 0.325 / 2.94, 0.88 | 502 / 0.054 / 0.109 / 0.69, 0.18 |
| parabolic | 4 | 1 | 395 / 0.958 / 3.486 / 31.41, 11.94 | 263 / 0.463 / 0.840 / 4.17, 1.26 |
| parabolic | 5 | 0.1 | 1705 / 0.017 / 0.046 / 0.46, 0.07 | 1246 / 0.014 / 0.029 / 0.16, 0.03 |
| parabolic | 5 | 0.3 | 1164 / 0.076 / 0.450 / 5.32, 0.72 | 862 / 0.055 / 0.094 / 0.58, 0.11 |
| parabolic | 5 | 1 | 586 / 0.758 / 2.536 / 16.45, 4.33 | 375 / 0.367 / 0.662 / 3.26, 0.96 |

At σ = 1 px the worst ray of the median seed is now 3–4° (was 15–31°) and the worst
seed's RMS ≤ 1.3° (was 42° fisheye, 12° parabolic, 4 translations), for 10–40 % fewer rays
(the grazing crossings left out). Cost: ~1.4× the CPU time of before (the converged refit).
Curves traced from images: benchmarks/selfcal_flow_traced.py.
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
