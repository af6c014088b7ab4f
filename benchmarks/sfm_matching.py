"""Matching between calibrated cameras filtered by the generic epipolar constraint
(core/sfm/matching.py): precision and recall of the kept matches against the true
geometry, the motion's error, and time — on simulated matches with 25 % outliers and
0.3 px noise for several camera pairs, with OpenCV's findEssentialMat (RANSAC) +
recoverPose on the same matches where it applies (two cameras whose rays all look
forward: pinhole–pinhole), and on the rendered pinhole + fisheye room corner (SIFT).

    python benchmarks/sfm_matching.py          # markdown tables on stdout
"""
from __future__ import annotations

import time

import cv2
import numpy as np

from core.sfm.matching import match_images
from core.sfm.matching import filter_matches, ray_residuals
from core.sim import make_camera

R_TRUE = cv2.Rodrigues(np.array([0.03, -0.2, 0.02]))[0]
T_TRUE = np.array([2.5, 0.2, 0.4])
PAIRS = (("pinhole", "pinhole"), ("pinhole", "fisheye"), ("stereo", "pinhole"), ("rig", "fisheye"))
SEEDS = range(5)


def angle_deg(R) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def scene(types, seed, n=300, outliers=0.25, noise=0.3):
    """(cam1, cam2, px1, px2, true (n,) bool): matches of points seen by both, a fraction
    replaced by random pixels, Gaussian pixel noise in both images."""
    c1, c2 = make_camera(types[0], seed=1), make_camera(types[1], seed=2)
    rng = np.random.default_rng(seed)
    X1 = rng.uniform([-4, -3, 9], [4, 3, 16], size=(8 * n, 3))
    p1, p2 = c1.project(X1), c2.project((X1 - T_TRUE) @ R_TRUE)
    ok = (np.isfinite(p1).all(1) & np.isfinite(p2).all(1) & c1.in_image(p1, margin=2)
          & c2.in_image(p2, margin=2))
    p1, p2 = p1[ok][:n], p2[ok][:n]
    bad = rng.choice(n, int(outliers * n), replace=False)
    w, h = c2.image_size
    p2[bad] = rng.uniform([0, 0], [w - 1, h - 1], size=(len(bad), 2))
    p1 = p1 + rng.normal(scale=noise, size=p1.shape)
    p2 = p2 + rng.normal(scale=noise, size=p2.shape)
    true = np.ones(n, bool)
    true[bad] = False
    return c1, c2, p1, p2, true


def opencv(c1, c2, p1, p2):
    """(kept (n,) bool, R, t) of findEssentialMat + recoverPose on normalised coordinates."""
    _, d1 = c1.unproject(p1)
    _, d2 = c2.unproject(p2)
    x1, x2 = d1[:, :2] / d1[:, 2:], d2[:, :2] / d2[:, 2:]
    f = 1.0 / np.median([1 / c1.fx, 1 / c2.fx])
    E, mask = cv2.findEssentialMat(x2, x1, np.eye(3), method=cv2.RANSAC, prob=0.999,
                                   threshold=2.0 / f)
    _, R, t, mask = cv2.recoverPose(E[:3], x2, x1, np.eye(3), mask=mask)
    return mask.ravel() > 0, R, t.ravel()


def simulated() -> None:
    print("Simulated matches: 300 per pair, 25 % random outliers, 0.3 px noise; mean over "
          f"{len(SEEDS)} seeds (kept, precision %, recall %, R error °, t direction error °, ms)\n")
    print("| pair | kept | precision % | recall % | R err ° | t err ° | time ms |")
    print("|---|---|---|---|---|---|---|")
    for types in PAIRS:
        for label, fn in (("Raycal", None), ("OpenCV", opencv)):
            if fn is not None and types != ("pinhole", "pinhole"):
                continue
            stats = []
            for seed in SEEDS:
                c1, c2, p1, p2, true = scene(types, seed)
                t0 = time.perf_counter()
                if fn is None:
                    m, mo = filter_matches(c1, c2, p1, p2, seed=seed)
                    kept, R, t = m.used(), mo.R, mo.t
                else:
                    kept, R, t = fn(c1, c2, p1, p2)
                stats.append((kept, true, R, t, time.perf_counter() - t0))
            kept = np.concatenate([s[0] for s in stats])
            true = np.concatenate([s[1] for s in stats])
            R_err = np.mean([angle_deg(s[2] @ R_TRUE.T) for s in stats])
            t_err = np.mean([np.degrees(np.arccos(np.clip(s[3] @ T_TRUE / np.linalg.norm(s[3])
                                                          / np.linalg.norm(T_TRUE), -1, 1))) for s in stats])
            secs = np.mean([s[4] for s in stats])
            print(f"| {'–'.join(types)} ({label}) | {kept.sum() / len(stats):.0f} | "
                  f"{100 * np.mean(true[kept]):.1f} | {100 * np.mean(kept[true]):.1f} | {R_err:.3f} | "
                  f"{t_err:.3f} | {1000 * secs:.0f} |")


def rendered() -> None:
    from app.steps.sfm.demo import demo_views

    (img0, cam0, _, _), (img1, cam1, R, t) = demo_views()
    t0 = time.perf_counter()
    m, mo = match_images(img0, img1, cam0, cam1)
    secs = time.perf_counter() - t0
    true = ray_residuals(cam0, cam1, m.pixels_a, m.pixels_b, R, t) < 2.5
    kept = m.used()
    print("\nRendered room corner, pinhole 640×480 + fisheye 1280×960 (SIFT, ratio 0.75, mutual; "
          "'true': within 2.5 px of the true epipolar curve)\n")
    print("| matches | kept | precision % | recall % | R err ° | t err ° | time ms |")
    print("|---|---|---|---|---|---|---|")
    t_err = np.degrees(np.arccos(np.clip(mo.t @ t / np.linalg.norm(mo.t) / np.linalg.norm(t), -1, 1)))
    print(f"| {len(m)} | {kept.sum()} | {100 * np.mean(true[kept]):.1f} | {100 * np.mean(kept[true]):.1f} | "
          f"{angle_deg(mo.R @ R.T):.3f} | {t_err:.3f} | {1000 * secs:.0f} |")


if __name__ == "__main__":
    simulated()
    rendered()
