"""Time of the complete generic calibration and of its bundle adjustment vs problem size.

For K grids × N points per grid (per-pixel matches of a simulated pinhole, σ = 0.5 px,
every grid seeing the same N pixels), measures:

* ``chain``: :func:`core.calib.calibrate_generic` with ``bundle=False`` (pixel table,
  reference choice, linear initialisation, pose chaining, ray fitting, model and
  residuals);
* ``BA``: the reprojection-weighted bundle adjustment of the chained result
  (:func:`core.calib.bundle.bundle_adjust`, Schur-complement Levenberg–Marquardt);
* the final per-coordinate reprojection RMS against σ·√(1 − p/n).

Then fits ``time ∝ (K·N)^b`` by least squares on the log–log points and prints b.

    python benchmarks/calibration_scaling.py            # grids 5…200 × points 50…2000
    python benchmarks/calibration_scaling.py --quick    # a smaller sweep
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from core.calib.bundle import bundle_adjust
from core.calib.chain import bundle_problem, calibrate_generic
from core.matches import ImageMatches, MatchSet
from core.sim import make_camera

SIGMA = 0.5


def scene(K: int, N: int, seed: int = 0):
    """K large grids facing a pinhole, each seeing the same N random pixels."""
    cam = make_camera("pinhole", image_size=(1280, 960), seed=seed)
    rng = np.random.default_rng(seed)
    px = rng.uniform([40, 40], [1240, 920], (N, 2))
    o, d = cam.unproject(px)
    ms = MatchSet(image_size=cam.image_size)
    for k in range(K):
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        ang = np.radians(rng.uniform(15, 40))
        Kx = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
        Rt = np.eye(3) + np.sin(ang) * Kx + (1 - np.cos(ang)) * Kx @ Kx
        R = Rt @ np.diag([1.0, -1.0, -1.0])            # printed side (+z) toward the camera
        t = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(15, 30)])
        pn = px + rng.normal(0, SIGMA, px.shape)
        on, dn = cam.unproject(pn)
        n = R[:, 2]
        lam = ((t - on) @ n) / (dn @ n)
        q = (on + lam[:, None] * dn - t) @ R
        q[:, 2] = 0.0
        ms.add_image(ImageMatches.new(f"g{k:03d}", px, np.arange(N), q))
    return ms


def run(K: int, N: int):
    ms = scene(K, N)
    t0 = time.perf_counter()
    cal = calibrate_generic(ms, "central", bundle=False, robust=False)
    t_chain = time.perf_counter() - t0
    # the final bundle adjustment on the chained result (weights included in its time)
    t0 = time.perf_counter()
    prob, st, _ = bundle_problem(cal, ms, weights=True)
    sol = bundle_adjust(prob, st, max_nfev=30)
    t_ba = time.perf_counter() - t0
    per_coord = float(np.sqrt(np.mean(sol.residuals ** 2)))
    expected = SIGMA * np.sqrt(1 - sol.n_params / sol.n_residuals)
    return t_chain, t_ba, sol.nfev, per_coord, expected, sol.n_params


def fit_exponent(n, t) -> float:
    A = np.column_stack([np.log(n), np.ones(len(n))])
    return float(np.linalg.lstsq(A, np.log(t), rcond=None)[0][0])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smaller sweep")
    args = ap.parse_args()
    if args.quick:
        sizes = [(5, 50), (5, 200), (10, 200), (20, 200), (20, 500), (50, 500)]
    else:
        sizes = [(5, 50), (5, 500), (5, 2000), (10, 200), (20, 200), (20, 2000), (50, 500),
                 (100, 500), (200, 50), (200, 500), (200, 2000)]
    print("| grids | points/grid | observations | params | chain s | BA s | BA iters "
          "| RMS px (per coord) | σ√(1−p/n) |")
    print("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for K, N in sizes:
        tc, tb, it, rms, exp, p = run(K, N)
        rows.append((K * N, tc, tb))
        print(f"| {K} | {N} | {K * N} | {p} | {tc:.2f} | {tb:.2f} | {it} | {rms:.4f} "
              f"| {exp:.4f} |", flush=True)
    n = np.array([r[0] for r in rows], float)
    print()
    print(f"growth exponent (time ∝ observations^b): chain b = "
          f"{fit_exponent(n, [r[1] for r in rows]):.2f}, bundle adjustment b = "
          f"{fit_exponent(n, [r[2] for r in rows]):.2f}")


if __name__ == "__main__":
    main()
