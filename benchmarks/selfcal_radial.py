"""Radially symmetric self-calibration (docs/algorithms.md §9, experiment E10; thesis
ch. 10): prints markdown tables.

    PYTHONPATH=. OPENBLAS_NUM_THREADS=1 python benchmarks/selfcal_radial.py
        [--skip-real | --only-real | --boards | --coverage FIRST:LAST [--noise PX]]
        [--set NAME] [--pairs N]

1. Distortion-centre sensitivity (thesis §10.5: centres misplaced by 25 and 50 px on a
   1024×768 image fail visibly), as a curve: a simulated fisheye, two views of a plane,
   dense matches on a pixel grid (not on exact circles), calibrated at the true centre
   and at centres misplaced by 0…50 px; the ray-angle error of the recovered profile
   (the scale fixed by least squares on tan θ), in degrees.
2. E10 analogue: the centre search from the image centre, profile errors, the rank of
   K for the central fisheye (with and without 0.1 px match noise) and the non-central
   spherical mirror; then the thesis's E10 figures side by side with ours.
3. Real check, no target geometry used: chessboard corners of a fisheye set
   (ros_fisheye_mono_8x6) and catadioptric sets (ocamcalib_mei_catadioptric, rays to
   ≈ 101° from the axis; ocamcalib_kaidan_catadioptric, to ≈ 133°) matched
   between image pairs *by their ids only*, densified by piecewise-cubic interpolation
   (the thesis's sparse matches → interpolation), self-calibrated (the search starts at
   the image centre, or at the mirror rim's conic for the catadioptric set); compared
   with the grid calibration (OpenCV-style "fisheye", Mei's "unified") of the same
   images: ray angles from the axis (0…180°: the profile is angular, so rays at and
   beyond 90° are compared like any other), in degrees, after the free scale (the gauge
   tan θ ↦ s tan θ) is fitted, circle by
   circle (the grid model's angle averaged around each circle of the self-calibrated
   centre) and pixel by pixel (the angle between the two rays of each pixel inside the
   outermost circle: it also sees a misplaced centre), and the centre's distance from
   the grid calibration's principal point. Five variants: the thesis's factorisation
   (the rank-1 model fitted on the circles' matches, core/selfcal/radial_central.py;
   rings 1 px wide) at the centre searched by the azimuth score (eq. 10.2, the
   thesis's), at the centre searched by the transfer score (core/selfcal/radial_centre.py:
   the joint model's transfer error on the corners of every image with the next, the
   measured corners, not densified), and at the grid calibration's principal point; the
   joint refinement (core/selfcal/radial_refine.py) on those corners that ends the
   transfer search (centre free); that refinement with the centre held at the principal
   point. The factorisation's pairs are the reference (most corners) with the views
   whose board covers most of the reference board's radius range (a circle is used only
   where both have matches); the densification error is each corner predicted from the
   others by the interpolant.
   Measured 2026-12-24 (CPU time, one run on a loaded machine, pixel by pixel RMS and
   centre error; the transfer search is the default since then, warm-started; the
   previous version's figures in brackets from its own run):
   ros_fisheye_mono_8x6: azimuth search 13.1° at 66 px (it falls towards candidates
   that keep only 3 circles), transfer search 0.34° at 1.6 px (σ 0.9 px), at the
   principal point 0.10°, refined 0.34° at 1.6 px, held 0.073°; 27 s and 24 s (153 s);
   ocamcalib_mei_catadioptric: azimuth 2.5° at 7.8 px, transfer 1.34° at 4.1 px (σ 0.9
   px), at the principal point 0.51°, refined 1.10° at 4.1 px, held 0.21° (0.15°);
   14 s and 15 s (41 s);
   ocamcalib_kaidan_catadioptric: azimuth 29° at 48 px, transfer 4.2° at 1.1 px (σ 0.23
   px), at the principal point 4.9°, refined 1.04° at 1.1 px, held 0.70°; 19 s and 29 s
   (200 s);
   ccalib_omnidir_catadioptric: azimuth 3.9° at 12.9 px, transfer 4.4° at 8.0 px (σ 0.8
   px), at the principal point 3.6°, refined 3.6° at 8.0 px, held 2.3°; 117 s and 35 s;
   its grid model has tangential terms,
   p1 = 0.019, which no radially symmetric model follows.
   The pixel-by-pixel figure is dominated by the centre near the axis (1 px there is
   ≈ 0.2° on ros); the refined centre's distance from the principal point is of the
   size that simulated boards with the same noise show (``--boards``), i.e. what such
   data determine.
   Rerun after the chain-rule Jacobian and the new centre σ (2026-12-24, loaded machine):
   every column as above to the digits given (but mei's principal-point factorisation, 0.27°); transfer
   search CPU 23, 7, 14, 12 s (ros, mei, kaidan, ccalib); centre σ (0.74, 0.80),
   (1.03, 0.89), (0.20, 0.19), (0.84, 0.91) px.
4. ``--boards``: the transfer-score search on simulated boards (core/sim/plane_boards.py,
   a 9 × 6 board's corners on arcs of ≈ 100–200°, 12 views, noise 0.2 and 0.5 px),
   started 25 and 50 px off. Measured 2026-12-24, centre error (seeds 0, 1): from 25 px
   off 1.5, 4.1 px (0.2 px noise) and 2.6, 7.0 px (0.5 px); from 50 px off 1.5, 3.2 px
   and 2.5, 5.0 px; 50–82 s CPU each (before the warm starts).
5. ``--coverage FIRST:LAST``: the centre's standard error against the truth on simulated
   boards (12 views, ``--noise`` px, the default search from 40 px off), per seed, and
   the coverage (within 2σ per axis; inside the 95 % ellipse) of the search's σ (the
   grid's profile likelihood times the design effect, core/selfcal/radial_covariance.py)
   and, from the same search, of the σ it reported before (the profile likelihood
   alone); ``--camera`` picks the simulated camera. Measured 2026-12-24, seeds 0–29 at
   0.3 and 1 px, within 2σ u / v and inside the 95 % ellipse: 93 / 97 % and 97 % at
   0.3 px, 90 / 90 % and 87 % at 1 px (the σ before: 87 / 87 % and 80 %, 90 / 83 % and
   73 %); table in docs/algorithms.md §9.4.
"""
from __future__ import annotations

import argparse
import glob
import os
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from core.errors import RaycalError
from scipy.optimize import minimize_scalar

from core.selfcal import RadialOptions, ViewPair, boundary_centre, calibrate_at, rays_of_pixels, \
    self_calibrate_radial
from core.selfcal.radial_centre import SCORE_MATCHES, profile_covariance, refined
from core.selfcal.radial_matching import densify_sparse
from core.selfcal.radial_profile import gauge
from core.sim.plane_views import circle_matches, dense_matches, plane_views, radial_camera, true_angles, \
    true_cones

SIZE = (1024, 768)
DATA = os.environ.get("RAYCAL_DATA", str(Path(__file__).resolve().parents[2] / "shared" / "data"))
#: (data set, target, grid-calibration model, search start, factorisation pairs): a fisheye
#: set and catadioptric ones, whose rays reach beyond 90° from the axis (the boards sit
#: around the mirror, so fewer boards share circles with the reference)
REAL_SETS = (("ros_fisheye_mono_8x6", "chessboard:8x6:1", "fisheye", "image", 8),
             ("ocamcalib_mei_catadioptric", "chessboard:8x6:1", "unified", "boundary", 3),
             ("ocamcalib_kaidan_catadioptric", "chessboard:11x7:1", "unified", "boundary", 3),
             ("ccalib_omnidir_catadioptric", "chessboard:9x6:1", "unified", "boundary", 3))


def fit_gauge(theta_est, theta_true) -> float:
    """The central gauge s (tan θ ↦ s tan θ) that best fits the angles (rad) in least squares."""
    ok = np.isfinite(theta_true) & np.isfinite(theta_est)
    res = minimize_scalar(lambda ls: float(np.mean((gauge(theta_est[ok], np.exp(ls)) - theta_true[ok]) ** 2)),
                          bounds=(-8.0, 8.0), method="bounded", options={"xatol": 1e-10})
    return float(np.exp(res.x))


def angle_errors_deg(theta_est, theta_true) -> np.ndarray:
    """Ray-angle differences (deg) of central profiles (angles rad, every direction on
    the sphere) after the best gauge tan θ ↦ s tan θ (the free scale)."""
    ok = np.isfinite(theta_true) & np.isfinite(theta_est)
    return np.degrees(gauge(theta_est[ok], fit_gauge(theta_est, theta_true)) - theta_true[ok])


def dense_pair(views, noise=0.0, seed=0, step=5.0):
    rng = np.random.default_rng(seed)
    p, q = dense_matches(views, 1, step=step, ref=0)
    p2, q2 = dense_matches(views, 0, step=step, ref=1)
    if noise:
        q = q + rng.normal(0, noise, q.shape)
        q2 = q2 + rng.normal(0, noise, q2.shape)
    return ViewPair(p, q, q2, p2)


def centre_sensitivity() -> dict:
    """The error curve against the centre offset; returns {offset: (rms, max)} (deg)."""
    cam, fr = radial_camera("fisheye", SIZE)
    views = plane_views(cam, fr, 2, seed=1)
    pair = dense_pair(views)
    print("### Distortion-centre sensitivity (fisheye 1024×768, dense matches, noise-free)\n")
    print("Calibrated at centres misplaced along (0.8, 0.6) by the offset; the ray-angle error "
          "of the recovered profile after the scale is fixed; the bar is the max error.\n")
    print("| centre offset (px) | circles | s2/s1 of K | search score (px) | azimuth RMS (px) "
          "| ray-angle RMS (deg) | max (deg) | max error |")
    print("|---|---|---|---|---|---|---|---|")
    curve = {}
    for off in (0, 2, 5, 10, 15, 25, 35, 50):
        c = fr.centre + off * np.array([0.8, 0.6])
        fit = calibrate_at([pair], c, RadialOptions(kind="central", ring_width=2.0))
        e = angle_errors_deg(fit.profile.theta, true_angles(cam, fr, fit.profile.radii_px))
        s = fit.singular_values
        rms, mx = float(np.sqrt(np.mean(e ** 2))), float(np.abs(e).max())
        curve[off] = (rms, mx)
        bar = "█" * int(round(min(mx, 20.0)))
        print(f"| {off} | {len(fit.profile.radii_px)} | {s[1] / s[0]:.2e} | {fit.score:.3f} | "
              f"{fit.rms_px:.3f} | {rms:.3f} | {mx:.3f} | {bar} |")
    print()
    return curve


def _central_row(kind, noise, views, cam, fr):
    pair = dense_pair(views, noise)
    res = self_calibrate_radial([pair], SIZE, RadialOptions(kind="central", refine=False), steps=(4.0, 2.0, 1.0))
    fit = res.fit
    e = angle_errors_deg(fit.profile.theta, true_angles(cam, fr, fit.profile.radii_px))
    err = f"ray angle RMS {np.sqrt(np.mean(e ** 2)):.3f}°, max {np.abs(e).max():.3f}°"
    return fit, len(pair.first) + len(pair.back_first), err, None


def _noncentral_row(views, cam, fr):
    radii = np.arange(20.0, 290.0, 12.0) + 1.0
    p, q = circle_matches(views, 1, radii, 16, seed=1)
    p2, q2 = circle_matches(views, 0, radii, 16, seed=2, ref=1)
    fit = calibrate_at([ViewPair(p, q, q2, p2)], fr.centre, RadialOptions(kind="noncentral"))
    r_true, d_true = true_cones(cam, fr, fit.profile.radii_px)
    sl = r_true / d_true
    sign = np.sign(fit.profile.slope @ sl)                 # the z → −z gauge of the profile
    e = np.abs(sign * fit.profile.slope - sl) / np.abs(sl).max()
    dn, dt = fit.profile.d - fit.profile.d[0], d_true - d_true[0]
    ev = np.abs(dn / dn[-1] - dt / dt[-1]).max()
    err = (f"slope r/d max rel. error {e.max():.1e}, vertices (up to scale and shift) "
           f"{ev:.1e} (centre given)")
    span = float((d_true.max() - d_true.min()) / np.abs(d_true).mean())
    return fit, len(p) + len(p2), err, span


def e10() -> dict:
    print("### E10 analogue (1024×768)\n")
    print("| camera | model | matches | noise (px) | centre error (px) | s2/s1 | s3/s2 | profile error | time (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    out = {}
    for kind, model, noise in (("fisheye", "central", 0.0), ("fisheye", "central", 0.1),
                               ("sphere", "noncentral", 0.0)):
        cam, fr = radial_camera(kind, SIZE, (6.0, -4.0))
        views = plane_views(cam, fr, 2, seed=1)
        t0 = time.perf_counter()
        if model == "central":
            fit, n, err, span = _central_row(kind, noise, views, cam, fr)
        else:
            fit, n, err, span = _noncentral_row(views, cam, fr)
        s = fit.singular_values
        cerr = np.linalg.norm(fit.centre - fr.centre)
        out[(kind, noise)] = dict(fit=fit, n=n, span=span, cerr=cerr)
        print(f"| {kind} | {model} | {n} | {noise} | {cerr:.2f} | {s[1] / s[0]:.2e} | {s[2] / s[1]:.2e} | "
              f"{err} | {time.perf_counter() - t0:.1f} |")
    print()
    return out


def thesis_side_by_side(curve: dict, rows: dict) -> None:
    """E10's figures of the thesis (§10.5; no numbers beyond these are given) next to ours."""
    fe, sp = rows[("fisheye", 0.0)], rows[("sphere", 0.0)]
    per = [len(f.inliers) for d in fe["fit"].directions for f in d.fits.values()]
    s = sp["fit"].singular_values
    print("### E10: the thesis (§10.5) side by side\n")
    print("| item | thesis | here (simulation) |")
    print("|---|---|---|")
    print(f"| matches on the plane | 270 Harris/NCC matches (Fig. 10.2) | {fe['n']} dense matches "
          f"(fisheye), {sp['n']} on circles (sphere) |")
    print(f"| matches per circle | 5, RANSAC | RANSAC over 5-match samples; ≥ 8 per circle kept, "
          f"{min(per)}–{int(np.median(per))}–{max(per)} (min–median–max, fisheye) |")
    for off in (25, 50):
        print(f"| centre misplaced by {off} px | visible failure (ring artifacts, exploding outer radii) "
              f"| ray-angle error RMS {curve[off][0]:.2f}°, max {curve[off][1]:.2f}° "
              f"(true centre: {curve[0][0]:.3f}° / {curve[0][1]:.3f}°) |")
    print(f"| centre search from the image centre | grid search, no error figure | "
          f"{fe['cerr']:.2f} px (noise-free), {rows[('fisheye', 0.1)]['cerr']:.2f} px (0.1 px noise) |")
    print(f"| spherical catadioptric, rank of K | 2 | 2 (s2/s1 {s[1] / s[0]:.1e}, s3/s2 {s[2] / s[1]:.1e}) |")
    print(f"| vertices of the non-central cones | closely spaced on the axis | spread "
          f"{sp['span']:.2f} of the mean vertex distance (true), recovered up to the §9.3 gauge |")
    print()


def board_search(n_views: int = 12, seeds=(0, 1)) -> None:
    """The transfer-score centre search on board-like views (core/sim/plane_boards.py:
    a 9 × 6 board's corners, short arcs, noise per corner), started 25 and 50 px off."""
    from core.selfcal import search_centre
    from core.sim.plane_boards import arc_spans_deg, board_corners, consecutive_pairs

    print(f"### Centre search on simulated boards (fisheye 1024×768, {n_views} views, transfer score)\n")
    print("| start offset (px) | noise (px) | seed | arcs (deg, min–max) | centre error (px) | score (px) | CPU (s) |")
    print("|---|---|---|---|---|---|---|")
    cam, fr = radial_camera("fisheye", SIZE, (3.0, -2.0))
    for off in (25.0, 50.0):
        for noise in (0.2, 0.5):
            for seed in seeds:
                corners = board_corners(cam, fr, n_views, seed=seed, noise_px=noise)
                spans = arc_spans_deg(corners, fr.centre)
                ang = np.random.default_rng(seed).uniform(0, 2 * np.pi)
                t0 = time.process_time()
                s = search_centre(consecutive_pairs(corners), fr.centre + off * np.array([np.cos(ang), np.sin(ang)]),
                                  RadialOptions(kind="central", centre_score="transfer"), steps=(16.0,))
                r = s.refinement
                print(f"| {off:.0f} | {noise} | {seed} | {spans.min():.0f}–{spans.max():.0f} | "
                      f"{np.linalg.norm(r.centre - fr.centre):.1f} | {r.truncated_px:.3f} | "
                      f"{time.process_time() - t0:.0f} |")
    print()


def coverage(seeds, noise: float = 0.3, n_views: int = 12, offset: float = 40.0, camera: str = "fisheye") -> None:
    """The centre's standard error against the truth on simulated boards: the default
    search (RadialOptions(), default grid) started ``offset`` px off in a random
    direction, one row per seed, then the coverage (the fraction of runs whose true
    centre lies within 2 σ per axis, and inside the 95 % ellipse, χ²₂ < 5.99) of the
    search's σ (the grid's profile likelihood times the design effect,
    core/selfcal/radial_covariance.py) and, from the same search, of the σ it reported
    before (the grid's profile likelihood alone, on the score's matches)."""
    from core.selfcal import search_centre
    from core.sim.plane_boards import board_corners, consecutive_pairs

    print(f"### Centre standard error: coverage on simulated boards ({camera} 1024×768, {n_views} views, "
          f"noise {noise} px, start {offset:.0f} px off)\n")
    print("| seed | error u, v (px) | search σ_u, σ_v (px) | Mahalanobis² | grid quadratic σ_u, σ_v (px) "
          "| grid M² | CPU (s) |")
    print("|---|---|---|---|---|---|---|")
    cam, fr = radial_camera(camera, SIZE, (3.0, -2.0))
    rows = {"profile × design effect (search)": [], "grid quadratic (before)": []}
    cpu = []
    for seed in seeds:
        pairs = consecutive_pairs(board_corners(cam, fr, n_views, seed=seed, noise_px=noise))
        ang = np.random.default_rng(seed).uniform(0, 2 * np.pi)
        t0 = time.process_time()
        s = search_centre(pairs, fr.centre + offset * np.array([np.cos(ang), np.sin(ang)]))
        cpu.append(time.process_time() - t0)
        e = s.refinement.centre - fr.centre
        grid = s.level == 0
        quad = profile_covariance(s.centres[grid], s.scores[grid],            # as before: on the score's matches
                                  sum(min(len(p.first), SCORE_MATCHES) for p in pairs))
        cells = []
        for key, cov in (("profile × design effect (search)", s.centre_cov), ("grid quadratic (before)", quad)):
            if cov is None:
                cells += ["none", "–"]
                continue
            sg = np.sqrt(np.diag(cov))
            m2 = float(e @ np.linalg.solve(cov, e))
            rows[key].append((np.abs(e) < 2 * sg, m2, sg, e))
            cells += [f"{sg[0]:.2f}, {sg[1]:.2f}", f"{m2:.2f}"]
        print(f"| {seed} | {e[0]:+.2f}, {e[1]:+.2f} | " + " | ".join(cells) + f" | {cpu[-1]:.0f} |", flush=True)
    print()
    print("| σ | runs | within 2σ, u | within 2σ, v | inside the 95 % ellipse | mean Mahalanobis² (nominal 2) "
          "| error RMS u, v (px) | mean σ u, v (px) |")
    print("|---|---|---|---|---|---|---|---|")
    for key, rs in rows.items():
        if not rs:
            continue
        inside = np.array([r[0] for r in rs])
        m2 = np.array([r[1] for r in rs])
        sg = np.array([r[2] for r in rs])
        e = np.array([r[3] for r in rs])
        rms = np.sqrt(np.mean(e ** 2, axis=0))
        print(f"| {key} | {len(rs)} | {100 * inside[:, 0].mean():.0f} % | {100 * inside[:, 1].mean():.0f} % | "
              f"{100 * np.mean(m2 < 5.991):.0f} % | {m2.mean():.2f} | {rms[0]:.2f}, {rms[1]:.2f} | "
              f"{sg[:, 0].mean():.2f}, {sg[:, 1].mean():.2f} |")
    print(f"\nCPU of the search per run (σ included): median {np.median(cpu):.1f} s.\n")


def real_check(name: str, spec: str, model: str, n_pairs: int = 6, start_at: str = "image") -> None:
    from core.calib.compare import calibrate
    from core.targets import detect_images, parse_target

    paths = sorted(glob.glob(os.path.join(DATA, name, "images", "*")))
    ms = detect_images(paths, parse_target(spec))
    ids = [i for i in ms.ids() if len(ms[i].pixels) > 0]
    size = tuple(ms.image_size)
    grid = calibrate(ms, model)
    ref = max(ids, key=lambda i: len(ms[i].pixels))
    c0 = _start_centre(ms[ref].path, size, start_at)
    others = sorted((i for i in ids if i != ref),                  # circles need both boards
                    key=lambda i: -_radial_overlap(ms[ref].pixels, ms[i].pixels, c0))[:n_pairs]
    pairs, loo = [], []
    a = ms[ref]
    for j in others:
        b = ms[j]
        common, ia, ib = np.intersect1d(a.point_ids, b.point_ids, return_indices=True)
        if len(common) >= 12:
            pairs.append(densify_sparse(a.pixels[ia], b.pixels[ib], step=3.0))
            loo.append(_leave_one_out(a.pixels[ia], b.pixels[ib]))
    opts = RadialOptions(kind="central", ring_width=1.0, min_matches=12, refine=False)   # the factorisation
    corners = _consecutive_pairs(ms, ids)
    t0 = time.process_time()
    az = self_calibrate_radial(pairs, size, replace(opts, centre_score="azimuth", refine=False), start=c0,
                               steps=(8.0, 2.0))
    t_az = time.process_time() - t0
    t0 = time.process_time()
    res = self_calibrate_radial(pairs, size, replace(opts, refine=True), start=c0, matches=corners)
    t_search = time.process_time() - t0
    c_grid = np.array([grid.model.cx, grid.model.cy])
    print(f"### Real check: {name} ({len(ids)} images, {len(pairs)} pairs with image {ref}, target geometry unused)\n")
    e = np.concatenate(loo)
    print(f"Grid calibration ({model}) RMS {grid.rms_px():.3f} px. Densification error (each corner "
          f"predicted from the others by the interpolant, px): median {np.nanmedian(e):.2f}, "
          f"90 % {np.nanpercentile(e, 90):.2f}.\n")
    where = "the mirror rim's conic" if start_at == "boundary" else "the image centre"
    at_grid = calibrate_at(pairs, c_grid, opts)
    held = refined(corners, at_grid, replace(opts, refine=True), fix_centre=True)
    rows = []
    for label, fit in ((f"factorisation, centre searched by the azimuth score (eq. 10.2) from {where}", az.fit),
                       (f"factorisation, centre searched by the transfer score from {where}",
                        calibrate_at(pairs, res.fit.centre, opts)),
                       ("factorisation, centre held at the grid calibration's principal point", at_grid),
                       (f"joint refinement on the corners of {len(corners)} consecutive pairs (the transfer "
                        "search's, centre free)", res.fit),
                       ("joint refinement, centre held at the grid calibration's principal point", held)):
        rows.append(_report_real(label, fit, grid, model, pairs, c_grid, size))
    sg = res.centre_sigma
    print(f"CPU time: azimuth search and factorisation {t_az:.0f} s; transfer search, refinement and "
          f"factorisation {t_search:.0f} s. The searched centre's standard error: "
          f"{'none' if sg is None else f'({sg[0]:.2f}, {sg[1]:.2f}) px'}.\n")
    return rows


def _consecutive_pairs(ms, ids) -> list[ViewPair]:
    """Every image with the next one (ids in order), matched by corner ids, not
    densified: the refinement and the transfer score, unlike the factorisation, need no
    circles, and the interpolant's error (systematic, ≈ the densification error above)
    would bias the centre."""
    out = []
    for i, j in zip(ids[:-1], ids[1:]):
        common, ia, ib = np.intersect1d(ms[i].point_ids, ms[j].point_ids, return_indices=True)
        if len(common) >= 12:
            out.append(ViewPair(ms[i].pixels[ia], ms[j].pixels[ib]))
    return out


def _start_centre(path: str, size, start_at: str) -> np.ndarray:
    """The search's start: the image centre, or the mirror rim's conic (catadioptric, §9.4)."""
    if start_at == "boundary":
        return boundary_centre(cv2.imread(path, cv2.IMREAD_GRAYSCALE))
    return (np.asarray(size, float) - 1) / 2


def _radial_overlap(a: np.ndarray, b: np.ndarray, c0: np.ndarray) -> float:
    """px: the overlap of the two boards' image-radius ranges about c0 (a circle is used
    only where both views have matches, in both directions)."""
    ra, rb = np.linalg.norm(a - c0, axis=1), np.linalg.norm(b - c0, axis=1)
    return float(min(ra.max(), rb.max()) - max(ra.min(), rb.min()))


def _leave_one_out(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) px: each sparse match's partner in b predicted from the other matches by the
    piecewise-cubic interpolant of densify_sparse (NaN outside their hull)."""
    from scipy.interpolate import CloughTocher2DInterpolator

    out = np.full(len(a), np.nan)
    for k in range(len(a)):
        keep = np.arange(len(a)) != k
        q = CloughTocher2DInterpolator(a[keep], b[keep])(a[k:k + 1])[0]
        out[k] = np.linalg.norm(q - b[k])
    return out


def _pixel_angles(fit, grid_model, size, step: float = 16.0) -> np.ndarray:
    """(M,) deg: the angle between the self-calibrated ray (its free scale fitted) and
    the grid calibration's ray of each pixel of a ``step`` px lattice inside the
    outermost circle (both in camera frames, z along the axis)."""
    w, h = size
    u, v = np.meshgrid(np.arange(0.0, w, step), np.arange(0.0, h, step))
    px = np.column_stack([u.ravel(), v.ravel()])
    _, dg = grid_model.unproject(px)

    def angles(log_s):
        _, ds = rays_of_pixels(fit.profile.rescaled(np.exp(log_s)), fit.centre, px)
        cos = np.clip(np.einsum("ij,ij->i", ds, dg), -1.0, 1.0)
        a = np.degrees(np.arccos(cos))
        return a[np.isfinite(a)]

    best = minimize_scalar(lambda ls: float(np.mean(angles(ls) ** 2)), bounds=(-5.0, 5.0), method="bounded")
    return angles(best.x)


def _report_real(label, fit, grid, model, pairs, c_grid, size) -> None:
    # the grid calibration's ray angle from its axis at pixels centre + r̆ (cos θ, sin θ)
    th = np.linspace(-np.pi, np.pi, 24, endpoint=False)
    rad = fit.profile.radii_px
    px = fit.centre + np.stack([np.outer(rad, np.cos(th)), np.outer(rad, np.sin(th))], -1).reshape(-1, 2)
    _, d = grid.model.unproject(px)
    ang_grid = np.degrees(np.arccos(np.clip(d[:, 2], -1, 1))).reshape(len(rad), len(th))
    th_grid = np.radians(np.nanmean(ang_grid, axis=1))
    e = angle_errors_deg(fit.profile.theta, th_grid)
    spread = np.nanstd(ang_grid, axis=1)
    print(f"#### {label}\n")
    print("| figure | value |")
    print("|---|---|")
    print(f"| dense matches (all pairs, both directions) | {sum(len(p.first) + len(p.back_first) for p in pairs)} |")
    print(f"| self-calibrated distortion centre (px) | ({fit.centre[0]:.1f}, {fit.centre[1]:.1f}) |")
    print(f"| grid calibration ({model}) principal point (px) | ({c_grid[0]:.1f}, {c_grid[1]:.1f}) |")
    print(f"| centre error vs the principal point (px) | {np.linalg.norm(fit.centre - c_grid):.1f} |")
    print(f"| circles | {len(rad)} (r̆ {rad[0]:.0f}–{rad[-1]:.0f} px) |")
    print(f"| K: s2/s1 | {fit.singular_values[1] / fit.singular_values[0]:.3g} |")
    print(f"| azimuth RMS of the inliers (px) | {fit.rms_px:.3f} |")
    print(f"| ray angle vs grid calibration, RMS / max (deg) | {np.sqrt(np.nanmean(e ** 2)):.3f} / {np.nanmax(np.abs(e)):.3f} |")
    print(f"| grid model's own angle spread around a circle, median (deg) | {np.nanmedian(spread):.3f} |")
    a = _pixel_angles(fit, grid.model, size)
    pix = float(np.sqrt(np.mean(a ** 2)))
    print(f"| ray angle vs grid calibration pixel by pixel, RMS / max (deg) | "
          f"{pix:.3f} / {a.max():.3f} ({len(a)} pixels) |")
    if fit.refinement is not None:
        r = fit.refinement
        print(f"| joint refinement: transfer RMS (px), matches within 3 px, start | "
              f"{r.rms_px:.3f}, {100 * r.inlier_fraction:.1f} % of {r.n_matches}, {r.start} |")
    print()
    print("| r̆ (px) | grid angle (deg) | self-cal angle (deg) | difference (deg) |")
    print("|---|---|---|---|")
    th_self = gauge(fit.profile.theta, fit_gauge(fit.profile.theta, th_grid))
    for k in np.linspace(0, len(rad) - 1, 8).astype(int):
        a_g, a_s = np.degrees(th_grid[k]), np.degrees(th_self[k])
        print(f"| {rad[k]:.0f} | {a_g:.2f} | {a_s:.2f} | {a_s - a_g:+.3f} |")
    print()
    return pix, float(np.linalg.norm(fit.centre - c_grid))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--only-real", action="store_true")
    ap.add_argument("--boards", action="store_true", help="only the centre search on simulated boards")
    ap.add_argument("--coverage", type=str, metavar="FIRST:LAST",
                    help="only the centre's standard error on simulated boards, seeds FIRST..LAST-1")
    ap.add_argument("--noise", type=float, default=0.3, help="--coverage: corner noise, px")
    ap.add_argument("--camera", default="fisheye", help="--coverage: simulated camera (core/sim/plane_views.py)")
    ap.add_argument("--pairs", type=int, help="real check: image pairs with the reference (default: per set)")
    ap.add_argument("--set", action="append", help="real check: only this data set (repeatable)")
    args = ap.parse_args()
    if args.boards:
        board_search()
        return
    if args.coverage:
        first, last = (int(x) for x in args.coverage.split(":"))
        coverage(range(first, last), args.noise, camera=args.camera)
        return
    if not args.only_real:
        curve = centre_sensitivity()
        thesis_side_by_side(curve, e10())
    if not args.skip_real:
        summary = []
        for name, spec, model, start_at, n_pairs in REAL_SETS:
            if args.set and name not in args.set:
                continue
            try:
                summary.append((name, real_check(name, spec, model, n_pairs=args.pairs or n_pairs,
                                                 start_at=start_at)))
            except RaycalError as e:
                print(f"### Real check: {name}\n\nFailed: {e}\n")
        _summary(summary)


def _summary(summary) -> None:
    print("### Real check: summary (ray angle vs the grid calibration pixel by pixel, RMS deg; "
          "centre error vs its principal point, px)\n")
    print("| set | searched, azimuth score | searched, transfer score | centre at the principal point "
          "| refined (transfer search) | refined, centre held |")
    print("|---|---|---|---|---|---|")
    for name, rows in summary:
        print(f"| {name} | " + " | ".join(f"{p:.2f}° ({c:.1f} px)" for p, c in rows) + " |")
    print()


if __name__ == "__main__":
    main()
