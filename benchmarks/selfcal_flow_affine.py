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

Measured (8 seeds; per row: median over seeds of rays / median / RMS / max °, worst RMS °,
refusals), before (fixed 0.25 px merge radius, 0.01 consistency) → after (the noise-derived
tolerances and the weighted refit of core.selfcal.flow_affine):

| camera | n | σ | before | after |
|---|---|---|---|---|
| pinhole | 4 | 0.1 | 342 / 0.017 / 0.030 / 0.23, 0.06 | 630 / 0.002 / 0.004 / 0.03, 0.01 |
| pinhole | 4 | 0.3 | 12 / 0.040 / 0.057 / 0.10, 0.10, 1 refused | 628 / 0.007 / 0.011 / 0.10, 0.02 |
| pinhole | 4 | 1 | 10 / 0.13 / 0.16 / 0.31, 0.19, 6 refused | 590 / 0.031 / 0.078 / 0.63, 0.13 |
| pinhole | 5 | 0.3 | 35 / 0.051 / 0.079 / 0.21, 0.12, 1 refused | 1244 / 0.007 / 0.014 / 0.19, 0.02 |
| pinhole | 5 | 1 | 12 / 0.096 / 0.16 / 0.27, 0.20, 5 refused | 983 / 0.029 / 0.079 / 0.78, 0.12 |
| fisheye | 4 | 0.1 | 941 / 0.077 / 0.30 / 3.8, 1.7 | 772 / 0.030 / 0.072 / 0.55, 0.10 |
| fisheye | 4 | 0.3 | 24 / 0.23 / 0.36 / 0.72, 21.4, 1 refused | 728 / 0.036 / 0.17 / 2.1, 0.40 |
| fisheye | 4 | 1 | 29 / 0.60 / 0.70 / 1.8, 1.6, 1 refused | 449 / 0.51 / 2.3 / 15, 42 |
| fisheye | 5 | 0.1 | 1976 / 0.084 / 0.43 / 7.2, 32.5 | 1818 / 0.036 / 0.098 / 1.0, 0.20 |
| fisheye | 5 | 0.3 | 66 / 0.29 / 0.53 / 2.6, 7.0 | 1266 / 0.037 / 0.15 / 2.1, 0.21 |
| fisheye | 5 | 1 | 126 / 0.86 / 1.2 / 2.9, 38.2, 3 refused | 564 / 0.42 / 1.7 / 17.5, 2.1 |
| parabolic | 4 | 0.1 | 984 / 0.15 / 0.69 / 10.1, 14.3 | 862 / 0.019 / 0.041 / 0.22, 0.05 |
| parabolic | 4 | 0.3 | 18 / 0.25 / 0.35 / 0.75, 0.53, 1 refused | 618 / 0.069 / 0.33 / 2.9, 0.88 |
| parabolic | 4 | 1 | 2944 / 8.9 / 31.7 / 90, 46.1 | 395 / 0.96 / 3.5 / 31, 11.9 |
| parabolic | 5 | 0.1 | 1928 / 0.30 / 4.4 / 60, 37.6 | 1705 / 0.017 / 0.046 / 0.46, 0.07 |
| parabolic | 5 | 0.3 | 24 / 0.34 / 0.43 / 1.1, 22.6 | 1164 / 0.076 / 0.45 / 5.3, 0.72 |
| parabolic | 5 | 1 | 5450 / 13.2 / 36.0 / 90, 41.8 | 586 / 0.76 / 2.5 / 16.5, 4.3 |

At σ = 1 px a few rays per seed are still off by 10–30° (false memberships of nearly
coincident curves that the refit spreads but does not remove; fisheye, 4 translations: one
seed of 8 at 42° RMS).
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
