"""Mixed-camera epipolar geometry: the papers' experiments (docs/epipolar.md §6) rerun on
synthetic data.

    .venv/bin/python benchmarks/mixed_epipolar.py [--trials 200] [--b2-trials 8]
        [--hyper-trials 20] [--seed 0]

Prints markdown tables, side by side with the figures of [S] (Sturm, OMNIVIS 2002) and
[B] (Barreto & Daniilidis, CVPR 2006), and the indicative synthetic baselines of
docs/epipolar.md §6 ("docs baseline"):

* S-1 persp + para 3×4 F from 20 points: residual, epipolar circles through both epipoles;
* S-2 para self-calibration from a 7-point plane homography;
* S-3 perspective focal length by calibration transfer;
* B-1 [B] Table 1, null-space dimensions with both views 6-lifted;
* B-2 para + division, LO-RANSAC two-step (54 inliers + 47 outliers), corner distortion;
* persp · hyperbolic rank-3 F: noisy residual against the noise level, RANSAC at 30 %;
* estimation time per pair type (papers' linear solve, with refinement, RANSAC).
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from core import epipolar as ep
from core.epipolar import experiments as xp
from core.epipolar.synthetic import (PAIR_TYPES, add_noise, add_outliers, pair_cameras,
                                     sample_scene)

SIGMAS = (0.0, 0.25, 0.5, 1.0)


def med(vals):
    return float(np.median(vals)) if len(vals) else float("nan")


def fmt(x, nd=2):
    if not np.isfinite(x):
        return "–"
    if x != 0 and (abs(x) < 10 ** -nd or abs(x) >= 1e5):
        return f"{x:.1e}"
    return f"{x:.{nd}f}"


def s1(trials, rng):
    print("\n### S-1 — persp + para 3×4 F from 20 points ([S] Fig. 2/3)\n")
    print("| σ (px) | residual rms (px) | true epipoles → estimated circles, median / max (px) "
          "| paper |")
    print("|---|---|---|---|")
    for s in SIGMAS:
        rs = [xp.s1_trial(s, rng) for _ in range(trials)]
        paper = "no number; circles meet in both epipoles" if s == 0 else ""
        print(f"| {s} | {fmt(med([r['rms_px'] for r in rs]), 3)} | "
              f"{fmt(med([r['epipole_to_circles_median_px'] for r in rs]), 3)} / "
              f"{fmt(med([r['epipole_to_circles_px'] for r in rs]), 3)} | {paper} |")


def s2(trials, rng):
    print("\n### S-2 — para self-calibration from a 7-point plane homography ([S] §4.1)\n")
    print("| σ (px) | x0 / y0 / r error, median (%) | same in px | r² < 0 | paper (real data) | docs baseline |")
    print("|---|---|---|---|---|---|")
    base = {0.0: "0 / 0 / 0 %, 0 fail", 0.25: "3.5 / 7.6 / 3.0 %, 7 % fail",
            0.5: "7.1 / 14.5 / 6.3 %, 15 % fail", 1.0: "13.6 / 27.5 / 8.0 %, 29 % fail"}
    for s in SIGMAS:
        rs = [xp.s2_trial(s, rng) for _ in range(trials)]
        ok = [r for r in rs if not r["failed"]]
        pct = " / ".join(fmt(med([r[k] for r in ok]), 2) for k in ("x0_pct", "y0_pct", "r_pct"))
        px = " / ".join(fmt(med([r[k] for r in ok]), 2) for k in ("x0_px", "y0_px", "r_px"))
        fail = 100 * (1 - len(ok) / len(rs))
        paper = "x0 2 %, y0 0.6 %, r 5 % (σ unknown, < 1 px)" if s == 0.5 else ""
        print(f"| {s} | {pct} | {px} | {fail:.0f} % | {paper} | {base[s]} |")


def s3(trials, rng):
    print("\n### S-3 — perspective focal length by calibration transfer ([S] §4.3)\n")
    print("| σ (px) | median \\|Δf\\|/f, papers' linear F (fail) | same, Sampson-refined F (fail) "
          "| paper (real data) | docs baseline (linear) |")
    print("|---|---|---|---|---|")
    base = {0.0: "0 %", 0.25: "9.2 %", 0.5: "15.4 % (6 % fail)", 1.0: "28.3 % (18 % fail)"}
    for s in SIGMAS:
        rs = [xp.s3_trial(s, rng) for _ in range(trials)]
        cells = []
        for key in ("f_pct_linear", "f_pct"):
            v = np.array([r[key] for r in rs])
            cells.append(f"{fmt(med(v[np.isfinite(v)]), 2)} % ({100 * np.mean(~np.isfinite(v)):.0f} %)")
        paper = "about 8 % (points < 1 px)" if s == 0.5 else ""
        print(f"| {s} | {cells[0]} | {cells[1]} | {paper} | {base[s]} |")


def b1():
    print("\n### B-1 — [B] Table 1: dim null(Ψ), both views 6-lifted (ours / paper)\n")
    paper = {"P-H": (9, 1, 3, 3), "Hyper": (1, 0, 0, 0), "Parab": (3, 0, 1, 1), "Dist": (3, 0, 1, 1)}
    dims = xp.table1_null_dims(n=300, seed=0)
    print("| | " + " | ".join(xp.TABLE1_SENSORS) + " |")
    print("|---|" + "---|" * len(xp.TABLE1_SENSORS))
    for a in xp.TABLE1_SENSORS:
        cells = [f"{dims[(a, b)]} / {paper[a][j]}" for j, b in enumerate(xp.TABLE1_SENSORS)]
        print(f"| **{a}** | " + " | ".join(cells) + " |")
    same = all(dims[(a, b)] == paper[a][j] for a in xp.TABLE1_SENSORS
               for j, b in enumerate(xp.TABLE1_SENSORS))
    print(f"\n[B] Table 1 reproduced exactly: {'yes' if same else 'NO'}.")


def b2(trials, rng):
    print("\n### B-2 — para + division, LO-RANSAC two-step, 54 inliers + 47 outliers ([B] §6)\n")
    true = xp.true_corner_displacement()
    print(f"Ground truth: ξ_d = {xp.B2_XI:.4e} px⁻², corner displacement {true:.1f} px "
          f"(1280×853, centre at the image centre). Paper: 145.7 px, 54 of 101 inliers kept.\n")
    print("| σ (px) | trials | corner displacement median [IQR] (px) | inliers kept (of 54 true) | "
          "outliers accepted | docs baseline |")
    print("|---|---|---|---|---|---|")
    base = {0.0: "145.7", 0.5: "151.9 [131.3, 171.1]", 1.0: "168.9 [123.3, 226.9]"}
    for s in (0.0, 0.5, 1.0):
        rs = [xp.b2_trial(s, rng) for _ in range(trials)]
        ok = [r for r in rs if not r["failed"]]
        c = [r["corner_px"] for r in ok]
        q = np.percentile(c, [25, 75]) if c else [np.nan, np.nan]
        kept = med([r["true_inliers_kept"] for r in ok])
        acc = med([r["inliers"] - r["true_inliers_kept"] for r in ok])
        print(f"| {s} | {len(ok)}/{trials} | {fmt(med(c), 1)} [{fmt(q[0], 1)}, {fmt(q[1], 1)}] | "
              f"{fmt(kept, 0)} | {fmt(acc, 0)} | {base[s]} |")


def hyper(trials, rng, n=150):
    print(f"\n### Persp · hyperbolic 6×6 rank-3 F (eq. 31), N = {n}, {trials} scenes per row\n")
    print("Issue 7 asks for a noisy residual within 20 % of the noise level (0.8–1.2 σ) and "
          "RANSAC recovery with 30 % outliers. Residual = RMS of the combined curve distance "
          "on the noisy matches (the true F gives ≈ 1.0 σ); clean = the same on the noise-free "
          "matches. RANSAC: threshold 3σ, confidence 0.99, outliers replace image-2 points.\n")
    print("| pair | σ (px) | true F rms/σ | linear (papers) rms/σ | structured rms/σ, median "
          "[min, max] | clean rms/σ, median [max] | RANSAC 30 %: kept / accepted, median "
          "| RANSAC clean rms/σ, median [max] |")
    print("|---|---|---|---|---|---|---|---|")
    for k1, k2 in (("persp", "hyper"), ("hyper", "persp")):
        c1, c2 = pair_cameras(k1, k2)
        truth = ep.fundamental_from_cameras(c1, c2, k1, k2)
        for s in (0.25, 0.5, 1.0):
            r = {k: [] for k in ("true", "lin", "est", "clean", "kept", "acc", "rclean")}
            for _ in range(trials):
                _, (p1, p2) = sample_scene([c1, c2], n, rng)
                q1, q2 = add_noise(p1, s, rng), add_noise(p2, s, rng)

                def rms(f, a, b):
                    return np.sqrt(np.mean(ep.epipolar_residuals(f, a, b)[2] ** 2)) / s

                est = ep.estimate_fundamental(q1, q2, k1, k2)
                r["true"].append(rms(truth, q1, q2))
                r["lin"].append(rms(ep.estimate_fundamental(q1, q2, k1, k2, refine=False), q1, q2))
                r["est"].append(rms(est, q1, q2))
                r["clean"].append(rms(est, p1, p2))
                o1, o2, out = add_outliers(q1[:100], q2[:100], 0.3, rng,
                                           [c1.image_size, c2.image_size])
                res = ep.ransac_fundamental(o1, o2, k1, k2, threshold=3 * s, confidence=0.99,
                                            seed=0)
                r["kept"].append(100 * res.inliers[~out].mean())
                r["acc"].append(100 * res.inliers[out].mean())
                r["rclean"].append(rms(res.fundamental, p1[:100][~out], p2[:100][~out]))
            print(f"| {k1} · {k2} | {s} | {fmt(med(r['true']))} | {fmt(med(r['lin']))} | "
                  f"{fmt(med(r['est']))} [{fmt(min(r['est']))}, {fmt(max(r['est']))}] | "
                  f"{fmt(med(r['clean']))} [{fmt(max(r['clean']))}] | "
                  f"{fmt(med(r['kept']), 0)} % / {fmt(med(r['acc']), 0)} % | "
                  f"{fmt(med(r['rclean']))} [{fmt(max(r['rclean']))}] |")


def timing(rng, n=200):
    print(f"\n### Estimation time per pair type (N = {n}, σ = 0.5 px; RANSAC: 30 % outliers, "
          "threshold 1.5 px, confidence 0.99)\n")
    print("| pair | F size | rank | min N | linear (papers) ms | rms px | linear + refinement ms "
          "| rms px | RANSAC s | iterations | inliers kept |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for k1, k2 in PAIR_TYPES:
        c1, c2 = pair_cameras(k1, k2)
        _, (p1, p2) = sample_scene([c1, c2], n, rng)
        q1, q2 = add_noise(p1, 0.5, rng), add_noise(p2, 0.5, rng)
        spec = ep.pair_spec(k1, k2)
        row = [f"{k1} · {k2}", f"{spec.shape[0]}×{spec.shape[1]}", str(spec.rank), str(spec.min_n)]
        for refine in (False, True):
            t0 = time.perf_counter()
            f = ep.estimate_fundamental(q1, q2, spec, refine=refine)
            dt = time.perf_counter() - t0
            rms = np.sqrt(np.mean(ep.epipolar_residuals(f, q1, q2)[2] ** 2))
            row += [f"{1e3 * dt:.1f}", fmt(rms, 3)]
        o1, o2, out = add_outliers(q1, q2, 0.3, rng, [c1.image_size, c2.image_size])
        t0 = time.perf_counter()
        res = ep.ransac_fundamental(o1, o2, spec, threshold=1.5, confidence=0.99, seed=0)
        dt = time.perf_counter() - t0
        row += [f"{dt:.2f}", str(res.iterations), f"{100 * res.inliers[~out].mean():.0f} %"]
        print("| " + " | ".join(row) + " |")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=200, help="trials per noise level (S-1..S-3)")
    ap.add_argument("--b2-trials", type=int, default=8, help="trials per noise level (B-2)")
    ap.add_argument("--hyper-trials", type=int, default=20,
                    help="scenes per noise level (persp · hyperbolic accuracy)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    print("## Mixed-camera epipolar geometry — synthetic reruns of [S] and [B]")
    print("\nGeometry (docs/epipolar.md §6): para r = 230 px, centre (512, 384), 1024×768; "
          "perspective 640×480, f = 800 px, 1.9 m from the para camera; scene depth 1–5 m; "
          "Gaussian noise σ "
          f"on both images; medians over {args.trials} trials unless stated. Para mirror axis up, so "
          "the scene is imaged near the horizon circle.")
    b1()
    s1(args.trials, rng)
    s2(args.trials, rng)
    s3(args.trials, rng)
    b2(args.b2_trials, rng)
    hyper(args.hyper_trials, rng)
    timing(rng)
    return 0


if __name__ == "__main__":
    sys.exit(main())
