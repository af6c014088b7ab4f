"""Radially symmetric self-calibration (docs/algorithms.md §9, experiment E10): markdown tables.

    PYTHONPATH=. python benchmarks/selfcal_radial.py [--skip-real]

1. Distortion-centre sensitivity (thesis §10.5: centres misplaced by 25 and 50 px on a
   1024×768 image fail visibly): a simulated fisheye, two views of a plane, dense
   matches on a pixel grid (not on exact circles), calibrated at the true centre and at
   centres misplaced by 0…50 px; the ray-angle error of the recovered profile (the
   scale fixed by least squares on tan θ), in degrees.
2. E10 analogue: the centre search from the image centre, profile errors, the rank of
   K for the central fisheye and the non-central spherical mirror, with and without
   0.1 px match noise.
3. Real check, no target geometry used: chessboard corners of
   /work/shared/data/ros_fisheye_mono_8x6 matched between image pairs *by their ids
   only*, densified by piecewise-cubic interpolation (the thesis's sparse matches →
   interpolation), self-calibrated; compared with the grid calibration ("fisheye") of the
   same images: ray angles from the axis, in degrees, after the scale is fixed.
"""
from __future__ import annotations

import argparse
import glob
import os
import time

import numpy as np

from core.selfcal import RadialOptions, ViewPair, calibrate_at, self_calibrate_radial
from core.selfcal.radial_matching import densify_sparse
from core.sim.plane_views import circle_matches, dense_matches, plane_views, radial_camera, true_cones

SIZE = (1024, 768)
DATA = "/work/shared/data"


def angle_errors_deg(radii_px, r_est, r_true) -> np.ndarray:
    """Ray-angle differences (deg) after the best scale s on tan θ = r (central profiles)."""
    ok = np.isfinite(r_true) & np.isfinite(r_est)
    s = (r_est[ok] @ r_true[ok]) / (r_est[ok] @ r_est[ok])
    return np.degrees(np.arctan(s * r_est[ok]) - np.arctan(r_true[ok]))


def dense_pair(views, noise=0.0, seed=0, step=5.0):
    rng = np.random.default_rng(seed)
    p, q = dense_matches(views, 1, step=step, ref=0)
    p2, q2 = dense_matches(views, 0, step=step, ref=1)
    if noise:
        q = q + rng.normal(0, noise, q.shape)
        q2 = q2 + rng.normal(0, noise, q2.shape)
    return ViewPair(p, q, q2, p2)


def centre_sensitivity() -> None:
    cam, fr = radial_camera("fisheye", SIZE)
    views = plane_views(cam, fr, 2, seed=1)
    pair = dense_pair(views)
    print("### Distortion-centre sensitivity (fisheye 1024×768, dense matches, noise-free)\n")
    print("| centre offset (px) | circles | s2/s1 of K | azimuth RMS (px) | ray-angle RMS (deg) | max (deg) |")
    print("|---|---|---|---|---|---|")
    for off in (0, 5, 10, 25, 50):
        c = fr.centre + off * np.array([0.8, 0.6])
        fit = calibrate_at([pair], c, RadialOptions(kind="central", ring_width=2.0))
        r_true, _ = true_cones(cam, fr, fit.profile.radii_px)
        e = angle_errors_deg(fit.profile.radii_px, fit.profile.r, r_true)
        s = fit.singular_values
        print(f"| {off} | {len(fit.profile.radii_px)} | {s[1] / s[0]:.2e} | {fit.rms_px:.3f} | "
              f"{np.sqrt(np.mean(e ** 2)):.3f} | {np.abs(e).max():.3f} |")
    print()


def e10() -> None:
    print("### E10 analogue (1024×768)\n")
    print("| camera | model | matches | noise (px) | centre error (px) | s2/s1 | s3/s2 | profile error | time (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for kind, model, noise in (("fisheye", "central", 0.0), ("fisheye", "central", 0.1),
                               ("sphere", "noncentral", 0.0)):
        cam, fr = radial_camera(kind, SIZE, (6.0, -4.0))
        views = plane_views(cam, fr, 2, seed=1)
        t0 = time.perf_counter()
        if model == "central":
            pair = dense_pair(views, noise)
            res = self_calibrate_radial([pair], SIZE, RadialOptions(kind=model), steps=(4.0, 2.0, 1.0))
            fit = res.fit
            r_true, _ = true_cones(cam, fr, fit.profile.radii_px)
            e = angle_errors_deg(fit.profile.radii_px, fit.profile.r, r_true)
            err = f"ray angle RMS {np.sqrt(np.mean(e ** 2)):.3f}°, max {np.abs(e).max():.3f}°"
            n = len(pair.first) + len(pair.back_first)
        else:
            radii = np.arange(20.0, 290.0, 12.0) + 1.0
            p, q = circle_matches(views, 1, radii, 16, seed=1)
            p2, q2 = circle_matches(views, 0, radii, 16, seed=2, ref=1)
            pair = ViewPair(p, q, q2, p2)
            fit = calibrate_at([pair], fr.centre, RadialOptions(kind=model))
            r_true, d_true = true_cones(cam, fr, fit.profile.radii_px)
            sl = r_true / d_true
            e = np.abs(fit.profile.slope - sl) / np.abs(sl).max()
            err = f"slope r/d max rel. error {e.max():.1e} (centre given)"
            n = len(p) + len(p2)
        s = fit.singular_values
        cerr = np.linalg.norm(fit.centre - fr.centre)
        print(f"| {kind} | {model} | {n} | {noise} | {cerr:.2f} | {s[1] / s[0]:.2e} | {s[2] / s[1]:.2e} | "
              f"{err} | {time.perf_counter() - t0:.1f} |")
    print()


def real_check(name: str, spec: str, model: str, n_pairs: int = 6) -> None:
    from core.calib.compare import calibrate
    from core.targets import detect_images, parse_target

    paths = sorted(glob.glob(os.path.join(DATA, name, "images", "*")))
    ms = detect_images(paths, parse_target(spec))
    ids = [i for i in ms.ids() if len(ms[i].pixels) > 0]
    size = tuple(ms.image_size)
    grid = calibrate(ms, model)
    ref = max(ids, key=lambda i: len(ms[i].pixels))
    others = sorted((i for i in ids if i != ref), key=lambda i: -len(ms[i].pixels))[:n_pairs]
    pairs = []
    a = ms[ref]
    for j in others:
        b = ms[j]
        common, ia, ib = np.intersect1d(a.point_ids, b.point_ids, return_indices=True)
        if len(common) >= 12:
            pairs.append(densify_sparse(a.pixels[ia], b.pixels[ib], step=3.0))
    t0 = time.perf_counter()
    opts = RadialOptions(kind="central", ring_width=4.0, min_matches=12)
    res = self_calibrate_radial(pairs, size, opts, steps=(8.0, 2.0))
    t_search = time.perf_counter() - t0
    c_grid = np.array([grid.model.cx, grid.model.cy])
    print(f"### Real check: {name} ({len(ids)} images, {len(pairs)} pairs with image {ref}, target geometry unused)\n")
    for label, fit in (("centre searched from the image centre", res.fit),
                       ("centre fixed at the grid calibration's principal point",
                        calibrate_at(pairs, c_grid, opts))):
        _report_real(label, fit, grid, model, pairs, c_grid)
    print(f"Centre search and calibration: {t_search:.0f} s.\n")


def _report_real(label, fit, grid, model, pairs, c_grid) -> None:
    # the grid calibration's ray angle from its axis at pixels centre + r̆ (cos θ, sin θ)
    th = np.linspace(-np.pi, np.pi, 24, endpoint=False)
    rad = fit.profile.radii_px
    px = fit.centre + np.stack([np.outer(rad, np.cos(th)), np.outer(rad, np.sin(th))], -1).reshape(-1, 2)
    _, d = grid.model.unproject(px)
    ang_grid = np.degrees(np.arccos(np.clip(d[:, 2], -1, 1))).reshape(len(rad), len(th))
    tan_grid = np.tan(np.radians(np.nanmean(ang_grid, axis=1)))
    e = angle_errors_deg(rad, fit.profile.r, tan_grid)
    spread = np.nanstd(ang_grid, axis=1)
    print(f"#### {label}\n")
    print("| figure | value |")
    print("|---|---|")
    print(f"| dense matches (all pairs, both directions) | {sum(len(p.first) + len(p.back_first) for p in pairs)} |")
    print(f"| self-calibrated distortion centre (px) | ({fit.centre[0]:.1f}, {fit.centre[1]:.1f}) |")
    print(f"| grid calibration ({model}) principal point (px) | ({c_grid[0]:.1f}, {c_grid[1]:.1f}) |")
    print(f"| circles | {len(rad)} (r̆ {rad[0]:.0f}–{rad[-1]:.0f} px) |")
    print(f"| K: s2/s1 | {fit.singular_values[1] / fit.singular_values[0]:.3g} |")
    print(f"| azimuth RMS of the inliers (px) | {fit.rms_px:.3f} |")
    print(f"| ray angle vs grid calibration, RMS / max (deg) | {np.sqrt(np.nanmean(e ** 2)):.3f} / {np.nanmax(np.abs(e)):.3f} |")
    print(f"| grid model's own angle spread around a circle, median (deg) | {np.nanmedian(spread):.3f} |")
    print()
    print("| r̆ (px) | grid angle (deg) | self-cal angle (deg) | difference (deg) |")
    print("|---|---|---|---|")
    s = (fit.profile.r @ tan_grid) / (fit.profile.r @ fit.profile.r)
    for k in np.linspace(0, len(rad) - 1, 8).astype(int):
        a_g = np.degrees(np.arctan(tan_grid[k]))
        a_s = np.degrees(np.arctan(s * fit.profile.r[k]))
        print(f"| {rad[k]:.0f} | {a_g:.2f} | {a_s:.2f} | {a_s - a_g:+.3f} |")
    print()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--only-real", action="store_true")
    ap.add_argument("--pairs", type=int, default=3, help="real check: image pairs with the reference")
    args = ap.parse_args()
    if not args.only_real:
        centre_sensitivity()
        e10()
    if not args.skip_real:
        real_check("ros_fisheye_mono_8x6", "chessboard:8x6:1", "fisheye", n_pairs=args.pairs)


if __name__ == "__main__":
    main()
