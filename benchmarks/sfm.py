"""Generic structure from motion: experiment E8 rerun on the simulator, OpenCV's
two-view pipeline on the same matches, and a real check on a chessboard set.

    .venv/bin/python benchmarks/sfm.py [--sections e8,opencv,real] [--seeds 5]
        [--noise 0.5] [--set ros_fisheye_mono_8x6] [--model fisheye] [--limit N]
        [--ba-points 100,300] [--data ../shared/data]

Prints markdown tables:

* **e8** (spec E8, thesis Tables 8.1 and 8.3): the house scene (8 corners and points on 4
  walls and the roof) seen by a stereo rig + a 200° fisheye ("omni"), a pinhole + the
  fisheye and two pinholes, pixel noise σ = ``--noise`` px, ``--seeds`` scenes each. Linear
  motion (the spec's nullity check and fallbacks; the five-point solver for two central
  cameras where it fits better), mid-point triangulation, then the ray–point and the
  re-projection bundle adjustment, each from the same linear start: BA iterations, mean
  relative distance error (%), Δ planarity (% scene) and Δ orthogonality (degrees) of the
  walls, beside the thesis's figures (real images and manual matches, so indicative);
  the spec's metric ray–point cost with ‖t_1‖ held from the same start (the cost Raycal
  used before); and, as the noise floor, both BAs started at the ground truth. The
  simulator's stereo rig images each point in one of its cameras (the scale is then
  seen only weakly: the floor is ~4 %); "Stereo, both images" has every point in both
  cameras that see it, as a stereo pair matched in both its images.
* **opencv**: two pinholes, the same matches: ``cv2.undistortPoints`` +
  ``findEssentialMat`` (RANSAC) + ``recoverPose`` + ``triangulatePoints`` against
  Raycal's pipeline: the relative distance error and the time (median of repeats, as a
  ratio to OpenCV's measured in the same run).
* **real**: a chessboard set of ../shared/data, the camera calibrated by Raycal without
  the images of each pair (or triple), the board's corners reconstructed from the views'
  corners matched by corner id, against the board's geometry: relative distance error,
  planarity (% of the board's size) and the orthogonality of its rows and columns
  (degrees). SIFT finds too few matches on a chessboard (0–12 on the board per pair),
  so the real check with SIFT matches is ``benchmarks/sfm_randompattern.py`` (a random
  pattern).

* **ba** (``--sections ba``, not in the default): the ray–point BA of a pinhole + fisheye
  house of ``--ba-points`` points from one linear start, solved with sparse LSMR steps
  and with dense exact steps: time, iterations, final cost, time as a ratio to LSMR's.

Errors follow spec §7.5 (:mod:`core.sfm.evaluate`): both point sets scaled to unit sum of
squared distances to their centroid; relative distance errors over all point pairs.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import cv2
import numpy as np

from core.sfm.bundle import ray_point_ba
from core.sfm.evaluate import orthogonality, planarity, relative_distance_error, scene_size
from core.sfm.reconstruct import Tracks, reconstruct
from core.sfm.reprojection_ba import reprojection_ba
from core.sfm.start import observation_rays, observation_scales
from core.sim.sfm_scenes import sfm_scene

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
BOARDS = {"ros_fisheye_mono_8x6": (8, 6), "ocamcalib_fisheye190": (7, 6)}
E8_CASES = (("Stereo", "Omni", ("stereo", "fisheye")),
            ("Stereo, both images", "Omni", ("stereo", "fisheye")),
            ("Pinhole", "Omni", ("pinhole", "fisheye")),
            ("Pinhole", "Pinhole", ("pinhole", "pinhole")))
# thesis Table 8.1 (it, error %) per BA, "–" where not given; Table 8.3 (Δ planarity %,
# Δ orthogonality °) as (ray-point, re-projection): house for stereo + omni, the objects
# and the outdoor scenes for pinhole + omni (no house figures)
THESIS_81 = {("Stereo", "Omni"): {"ray-point": (26, 2.33), "reprojection": (7, 1.54)},
             ("Pinhole", "Omni"): {"ray-point": (18, 3.05), "reprojection": (5, 4.13)},
             ("Pinhole", "Pinhole"): {"parametric": (8, 2.88)}}
THESIS_83 = {("Stereo", "Omni"): ("house", (0.37, 0.27), (5.1, 3.5)),
             ("Pinhole", "Omni"): ("objects; outdoor", (0.38, 0.42, 0.59, 0.63),
                                   (3.8, 4.14, 4.2, 5.4))}
METHODS = ("linear", "ray-point", "reprojection")
# the spec's metric ray-point cost from the same linear start, ‖t_1‖ held at its linear value
# (Raycal's ray-point BA until it weighed by the pixel scale and freed the scale)
DISTANCE = "ray-point, metric cost, ‖t₁‖ held"
OPTIMA = ("ray-point from truth", "reprojection from truth")


# --- evaluation (spec §7.5, core.sfm.evaluate) -------------------------------------------------
def wall_planarity(P: np.ndarray, planes: np.ndarray) -> float:
    """Mean over the labelled planes (≥ 4 points) of their plane-fit residual, % of the
    scene size."""
    size = scene_size(P)
    return float(np.mean([planarity(P[planes == k], size) for k in _walls(planes)]))


def wall_orthogonality(P: np.ndarray, planes: np.ndarray, perpendicular) -> float:
    """Mean |angle − 90°| (degrees) of the perpendicular plane pairs (both ≥ 4 points)."""
    walls = set(_walls(planes))
    return orthogonality(P, planes, [(a, b) for a, b in perpendicular if {a, b} <= walls])


def _walls(planes: np.ndarray) -> list[int]:
    return [int(k) for k in np.unique(planes[planes >= 0]) if (planes == k).sum() >= 4]


def tracks_of(sc) -> Tracks:
    v, p = np.nonzero(sc.seen)
    return Tracks(v, p, sc.pixels[v, p])


def both_images_tracks(sc, seed: int) -> Tracks:
    """The scene's tracks with every point a rig view sees imaged by each of its
    sub-cameras that sees it (the simulator keeps one at random): a stereo pair matched
    in both its images, as the thesis's house presumably was; the same pixel noise."""
    rng = np.random.default_rng(1000 + seed)
    V, P, X = [], [], []
    for v, m in enumerate(sc.models):
        if not hasattr(m, "project_all"):
            p = np.flatnonzero(sc.seen[v])
            V.append(np.full(len(p), v)), P.append(p), X.append(sc.pixels[v, p])
            continue
        allp = m.project_all(sc.points_in(v))
        allp = allp + sc.noise_px * rng.standard_normal(allp.shape)
        seen = m.in_image(allp.reshape(-1, 2)).reshape(allp.shape[:2]) & np.isfinite(allp).all(2)
        p, _ = np.nonzero(seen)
        V.append(np.full(len(p), v)), P.append(p), X.append(allp[seen])
    return Tracks(np.concatenate(V), np.concatenate(P), np.concatenate(X))


# --- E8 -------------------------------------------------------------------------------------------
def e8_case(cams, seeds: int, noise: float, both: bool = False) -> dict:
    """Per method: lists of iterations, error, Δ planarity, Δ orthogonality; failures."""
    out = {m: {"it": [], "err": [], "plan": [], "orth": []} for m in METHODS + (DISTANCE,) + OPTIMA}
    out["failed"], out["methods"] = [], []
    for seed in range(seeds):
        sc = sfm_scene(cams, scene="house", n_points=60, noise_px=noise, seed=seed)
        try:
            tr = both_images_tracks(sc, seed) if both else tracks_of(sc)
            rec = reconstruct(sc.models, tr, ba="both", seed=seed)
        except Exception as e:                              # noqa: BLE001 (reported)
            out["failed"].append(f"seed {seed}: {e}")
            continue
        out["methods"].append(rec.motion.method)
        T = sc.points[rec.point_ids]
        labels = sc.planes[rec.point_ids]
        optimum = optima(sc, tr)
        keep = np.isfinite(rec.linear_points).all(1)
        optimum[DISTANCE] = ray_point_ba(*ba_inputs(sc, rec.linear_R, rec.linear_t,
                                                    rec.linear_points, rec.point_ids, tr)[:7],
                                         cost="distance", fix_scale=True)
        for m in METHODS + (DISTANCE,) + OPTIMA:
            if m in optimum:
                P = np.full((len(T), 3), np.nan)
                P[keep if m == DISTANCE else slice(None)] = optimum[m].points
            else:
                P = rec.points_of(m)
            ok = np.isfinite(P).all(1)
            b = optimum.get(m) or rec.bundles.get(m)
            out[m]["it"].append(b.iterations if b is not None else 0)
            out[m]["err"].append(relative_distance_error(P[ok], T[ok]))
            out[m]["plan"].append(wall_planarity(P[ok], labels[ok])
                                  - wall_planarity(T[ok], labels[ok]))
            out[m]["orth"].append(wall_orthogonality(P[ok], labels[ok], sc.perpendicular)
                                  - wall_orthogonality(T[ok], labels[ok], sc.perpendicular))
    return out


def ba_inputs(sc, R, t, X, ids, tr=None):
    """The BAs' inputs (view, point, A, B, R, t, points, pixel_scale) of the scene's
    observations from poses R, t and points X (P, 3) of the point ids (P,); the points
    that are NaN and their observations are left out."""
    tr = tracks_of(sc) if tr is None else tr
    obs = observation_rays(sc.models, tr.view, tr.point, tr.pixel)
    keep = np.isfinite(X).all(1)
    row = np.full(len(sc.points), -1)
    row[ids[keep]] = np.arange(keep.sum())
    ok = obs.ok & (row[tr.point] >= 0)
    return (tr.view[ok], row[tr.point[ok]], obs.A[ok], obs.B[ok], R, t, X[keep],
            observation_scales(sc.models, obs, tr.pixel, np.flatnonzero(ok)))


def optima(sc, tr=None) -> dict:
    """Both BAs started at the ground truth on the scene's observations: the optimum each
    cost reaches (the noise floor of the figures above); the scale held for two central
    cameras only."""
    *args, k = ba_inputs(sc, sc.R, sc.t, sc.points, np.arange(len(sc.points)), tr)
    central = all(m.kind == "central" for m in sc.models)
    return {"ray-point from truth": ray_point_ba(*args, pixel_scale=k, fix_scale=central),
            "reprojection from truth": reprojection_ba(*args, pixel_scale=k, fix_scale=central)}


def _thesis_cells(c1, c2, m):
    it, err = THESIS_81.get((c1, c2), {}).get(m, ("–", "–"))
    t83 = THESIS_83.get((c1, c2))
    if t83 is None or m not in METHODS[1:]:
        return it, err, "–", "–"
    k = METHODS.index(m) - 1
    plan = " / ".join(f"{v}" for v in t83[1][k::2])
    orth = " / ".join(f"{v}" for v in t83[2][k::2])
    return it, err, f"{plan} ({t83[0]})", f"{orth} ({t83[0]})"


def section_e8(seeds: int, noise: float) -> None:
    print(f"\n## E8: house scene, σ = {noise} px, {seeds} scenes per pair (mean; max in brackets)\n")
    print("| camera 1 | camera 2 | method | BA it | error % | Δ planarity % | Δ orthogonality ° "
          "| thesis it | thesis error % | thesis Δ planarity | thesis Δ orthogonality |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    notes = []
    for c1, c2, cams in E8_CASES:
        r = e8_case(cams, seeds, noise, both=c1.endswith("both images"))
        for m in METHODS + (DISTANCE,) + OPTIMA:
            d = r[m]
            if not d["err"]:
                continue
            cells = _thesis_cells(c1, c2, m)
            print(f"| {c1} | {c2} | {m} | {np.mean(d['it']):.1f} | {np.mean(d['err']):.2f} "
                  f"({np.max(d['err']):.2f}) | {np.mean(d['plan']):.2f} | {np.mean(d['orth']):.2f} "
                  f"| {cells[0]} | {cells[1]} | {cells[2]} | {cells[3]} |")
        if c1 == c2 == "Pinhole":
            print(f"| {c1} | {c2} | thesis: parametric BA | | | | | 8 | 2.88 | – | – |")
        motions = ", ".join(f"{k} ×{r['methods'].count(k)}" for k in sorted(set(r["methods"])))
        notes.append(f"* {c1} + {c2}: linear motion by {motions}"
                     + (f"; failed: {'; '.join(r['failed'])}" if r["failed"] else ""))
    print("\n" + "\n".join(notes))


# --- OpenCV's two-view pipeline on the same matches --------------------------------------------
def common_tracks(sc) -> tuple[Tracks, np.ndarray]:
    """Tracks of the points both views see, and those point indices (N,)."""
    both = np.flatnonzero(sc.seen[0] & sc.seen[1])
    v = np.repeat([0, 1], len(both))
    p = np.tile(both, 2)
    return Tracks(v, p, sc.pixels[v, p]), both


def opencv_points(models, pixels) -> np.ndarray:
    """(N, 3) points in view 0's frame from two pinholes' pixels (2, N, 2): undistortion,
    the five-point essential matrix (RANSAC, 1 px), recoverPose, triangulatePoints."""
    x = []
    for m, px in zip(models, pixels):
        K = np.array([[m.fx, 0, m.cx], [0, m.fy, m.cy], [0, 0, 1.0]])
        dist = np.array([m.k1, m.k2, m.p1, m.p2, m.k3])
        x.append(cv2.undistortPoints(px.reshape(-1, 1, 2), K, dist).reshape(-1, 2))
    E, mask = cv2.findEssentialMat(x[0], x[1], np.eye(3), cv2.RANSAC, 0.999,
                                   1.0 / models[0].fx)
    _, R, t, _ = cv2.recoverPose(E, x[0], x[1], np.eye(3), mask=mask)
    X = cv2.triangulatePoints(np.eye(3, 4), np.hstack([R, t]), x[0].T, x[1].T)
    return (X[:3] / X[3]).T


def _timed(fn, repeats: int) -> tuple[object, float]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, float(np.median(times))


def section_opencv(seeds: int, noise: float, repeats: int = 5) -> None:
    print(f"\n## Pinhole + pinhole against OpenCV, house scene, σ = {noise} px, {seeds} scenes\n")
    rows = {k: {"err": [], "t": []} for k in ("OpenCV", "linear", "ray-point", "reprojection")}
    for seed in range(seeds):
        sc = sfm_scene(("pinhole", "pinhole"), scene="house", n_points=60, noise_px=noise,
                       seed=seed)
        tr, both = common_tracks(sc)
        T = sc.points[both]
        X, t_cv = _timed(lambda: opencv_points(sc.models, sc.pixels[:, both]), repeats)
        rows["OpenCV"]["err"].append(relative_distance_error(X, T))
        rows["OpenCV"]["t"].append(t_cv)
        for k, ba in (("linear", "none"), ("ray-point", "ray-point"),
                      ("reprojection", "reprojection")):
            rec, t = _timed(lambda: reconstruct(sc.models, tr, ba=ba, seed=seed), repeats)
            ok = np.isfinite(rec.points).all(1)
            rows[k]["err"].append(relative_distance_error(rec.points[ok],
                                                          sc.points[rec.point_ids][ok]))
            rows[k]["t"].append(t / t_cv)
    print("| pipeline | error % (mean) | error % (max) | time / OpenCV's (median) |")
    print("|---|---|---|---|")
    for k, d in rows.items():
        ratio = 1.0 if k == "OpenCV" else float(np.median(d["t"]))
        print(f"| {k} | {np.mean(d['err']):.3f} | {np.max(d['err']):.3f} | {ratio:.1f} |")
    print(f"\nOpenCV's own time: median {1e3 * np.median(rows['OpenCV']['t']):.2f} ms per pair.")


# --- bundle adjustment's scaling -------------------------------------------------------------------
def ba_start(n_points: int, noise: float):
    """The ray–point BA's inputs (view, point, A, B, R, t, C) from the linear start of a
    pinhole + fisheye house of ``n_points`` points, noise σ px."""
    sc = sfm_scene(("pinhole", "fisheye"), scene="house", n_points=n_points, noise_px=noise, seed=1)
    tr = tracks_of(sc)
    rec = reconstruct(sc.models, tr, ba="none")
    rows = np.searchsorted(rec.point_ids, tr.point)
    ok = np.isfinite(rec.points[rows]).all(1)
    A, B = np.full((len(tr.view), 3), np.nan), np.full((len(tr.view), 3), np.nan)
    for v, m in enumerate(sc.models):
        sel = tr.view == v
        A[sel], B[sel] = m.unproject(tr.pixel[sel])
    ok &= np.isfinite(A).all(1)
    keep = np.unique(rows[ok])
    return (tr.view[ok], np.searchsorted(keep, rows[ok]), A[ok], B[ok], rec.R, rec.t,
            rec.points[keep])


def section_ba(sizes, noise: float) -> None:
    print("\n## Ray–point BA: sparse LSMR steps against the dense (exact) steps, same start\n")
    print("| points | observations | solver | time s | iterations | final ½Σ‖r‖² | time / sparse |")
    print("|---|---|---|---|---|---|---|")
    for n in sizes:
        args = ba_start(n, noise)
        out = {}
        for solver in ("lsmr", "exact"):      # "auto" picks lsmr beyond DENSE_LIMIT unknowns
            t0 = time.perf_counter()
            res = ray_point_ba(*args, fix_scale=True, tr_solver=solver)
            out[solver] = (time.perf_counter() - t0, res)
        for solver, (dt, res) in out.items():
            print(f"| {len(args[6])} | {len(args[0])} | {solver} | {dt:.2f} | {res.iterations} "
                  f"| {res.history[-1]:.8g} | {dt / out['lsmr'][0]:.1f} |")


# --- real check -------------------------------------------------------------------------------------
def board_orthogonality(P: np.ndarray, Q: np.ndarray) -> float:
    """Mean |angle − 90°| (degrees) between the board's fitted rows and columns: P (N, 3)
    reconstructed corners, Q (N, 3) their board coordinates (rows: equal y, columns: x)."""
    def directions(axis):
        out = []
        for v in np.unique(Q[:, axis]):
            sel = Q[:, axis] == v
            if sel.sum() >= 3:
                out.append(np.linalg.svd(P[sel] - P[sel].mean(0))[2][0])
        return np.array(out)
    rows, cols = directions(1), directions(0)
    ang = np.degrees(np.arccos(np.clip(np.abs(rows @ cols.T), 0, 1)))
    return float(np.mean(np.abs(90.0 - ang)))


def real_group(ms, model_name: str, views) -> dict:
    """One pair / triple of images: calibrate without them, reconstruct their common
    corners, compare with the board."""
    from core.calib.compare import calibrate
    ids = ms.ids()
    ims = [ms[ids[v]] for v in views]
    cal = calibrate(ms, model_name, exclude=tuple(im.image_id for im in ims))
    common = ims[0].point_ids
    for im in ims[1:]:
        common = np.intersect1d(common, im.point_ids)
    V, P, X = [], [], []
    for k, im in enumerate(ims):
        sel = np.isin(im.point_ids, common)
        V.append(np.full(sel.sum(), k))
        P.append(im.point_ids[sel])
        X.append(im.pixels[sel])
    rec = reconstruct([cal.model] * len(ims), Tracks(np.concatenate(V), np.concatenate(P),
                                                     np.concatenate(X)), ba="both")
    where = {int(p): i for i, p in enumerate(ims[0].point_ids)}
    Q = ims[0].points[[where[int(p)] for p in rec.point_ids]]
    out = {"views": views, "method": rec.motion.method,
           "n": f"{int(np.isfinite(rec.points).all(1).sum())}/{len(Q)}",
           "planar_warning": any("coplanar" in w for w in rec.warnings)}
    for m in METHODS:
        Pm = rec.points_of(m)
        ok = np.isfinite(Pm).all(1)
        Pm, Qm = Pm[ok], Q[ok]
        out[m] = (relative_distance_error(Pm, Qm), planarity(Pm), board_orthogonality(Pm, Qm),
                  rec.bundles[m].iterations if m in rec.bundles else 0)
    return out


def section_real(set_name: str, model_name: str, step: int = 5, limit: int = 0,
                 data: Path = DATA) -> None:
    from core.targets import detect_images, parse_target
    from core.targets.imageio import IMAGE_SUFFIXES
    cols, rows = BOARDS[set_name]
    folder = data / set_name / "images"
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    ms = detect_images(paths, parse_target(f"chessboard:{cols}x{rows}:1"))
    n = len(ms.ids())
    groups = [(i, i + step) for i in range(0, n - step, 2)]
    groups += [(i, i + step, i + 2 * step) for i in range(0, n - 2 * step, 4)]
    if limit:
        groups = [g for g in groups if len(g) == 2][:limit] + [g for g in groups if len(g) == 3][:limit]
    print(f"\n## Real check: {set_name}, {model_name} calibrated by Raycal without the "
          f"group's images; {n} boards, corners matched by id\n")
    print("| images | motion | corners | method | BA it | distance error % | planarity % board "
          "| rows ⟂ columns ° |")
    print("|---|---|---|---|---|---|---|---|")
    res = []
    for g in groups:
        r = real_group(ms, model_name, g)
        res.append(r)
        flag = " (planar ambiguity warned)" if r["planar_warning"] else ""
        for m in METHODS:
            e, pl, orth, it = r[m]
            print(f"| {'+'.join(str(v) for v in g)} | {r['method']}{flag} | {r['n']} | {m} "
                  f"| {it} | {e:.2f} | {pl:.3f} | {orth:.2f} |")
    print("\n| views | method | groups | median distance error % | median planarity % "
          "| median rows ⟂ columns ° | groups under 2 % error |")
    print("|---|---|---|---|---|---|---|")
    for k in (2, 3):
        sel = [r for r in res if len(r["views"]) == k]
        for m in METHODS:
            v = np.array([r[m][:3] for r in sel]).reshape(-1, 3)
            if not len(v):
                print(f"| {k} | {m} | 0/{len(sel)} | – | – | – | – |")
                continue
            print(f"| {k} | {m} | {len(v)}/{len(sel)} | {np.median(v[:, 0]):.2f} "
                  f"| {np.median(v[:, 1]):.3f} | {np.median(v[:, 2]):.2f} "
                  f"| {int((v[:, 0] < 2).sum())}/{len(v)} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sections", default="e8,opencv,real", help="e8,opencv,real,ba")
    ap.add_argument("--ba-points", default="100,300", help="ba: scene sizes (points)")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--noise", type=float, default=0.5)
    ap.add_argument("--set", default="ros_fisheye_mono_8x6", choices=sorted(BOARDS))
    ap.add_argument("--model", default="fisheye")
    ap.add_argument("--limit", type=int, default=0, help="real: the first N pairs and triples only")
    ap.add_argument("--data", type=Path, default=DATA, help="real: the data sets' folder")
    a = ap.parse_args()
    sections = a.sections.split(",")
    if "e8" in sections:
        section_e8(a.seeds, a.noise)
    if "opencv" in sections:
        section_opencv(a.seeds, a.noise)
    if "real" in sections:
        section_real(a.set, a.model, limit=a.limit, data=a.data)
    if "ba" in sections:
        section_ba([int(x) for x in a.ba_points.split(",")], a.noise)


if __name__ == "__main__":
    main()
