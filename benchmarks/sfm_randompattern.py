"""A real check of structure from motion where feature matching works: the random
pattern of ../shared/data/ccalib_multicam_randompattern seen by a rig of 5 wide-angle
cameras (856×480; files ``camera-timestamp.jpg``).

    .venv/bin/python benchmarks/sfm_randompattern.py [--model fisheye] [--limit N]
        [--step 2] [--data ../shared/data/ccalib_multicam_randompattern]

The rig is fixed and the pattern, a printed sheet, is moved by hand; at one instant two
cameras see mostly disjoint parts of it (0–24 common pattern keypoints), so the pairs
reconstructed are two images of one camera at two instants: the pattern's motion
between them is the relative motion (as the chessboard sets' real check in
``benchmarks/sfm.py``).

1. Every image is matched to the pattern image (``pattern_small.jpg``, 800×600) by SIFT
   (:func:`core.features.sift_matches`) and a homography RANSAC with a loose bound
   (``HOMOGRAPHY_PX``: the lens distortion and the sheet's bend are not a homography;
   the calibration's robust loss takes the rest): each match is a target point, its
   pattern pixel (Z = 0, pattern-pixel units), its id the pattern keypoint's.
2. The camera is calibrated by Raycal (``--model``) from its images without the pair's.
3. Each pair (a camera's images ``--step`` apart in time) is reconstructed
   (:func:`core.sfm.reconstruct.reconstruct`, ray–point and re-projection BA):
   * "pattern id": the keypoints both images matched to the same pattern keypoint;
   * "SIFT": SIFT between the two images, kept inside both images' pattern regions
     (the hulls of their pattern matches: the static background fits no motion of the
     pattern), filtered by the generic epipolar constraint
     (:func:`core.sfm.matching.filter_matches`); the figures use those of their points
     that image A also matched to the pattern (the ground truth);
   against the pattern's geometry (scale-free, spec §7.5): mean relative distance error
   (%) and planarity (% of the points' extent). The sheet is held by hand and visibly
   bent, so both have a floor that is not the reconstruction's (no physical ground
   truth exists for this set).

Prints markdown tables: one row per pair, match kind and method, then medians.
"""
from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "ccalib_multicam_randompattern"
HOMOGRAPHY_PX = 20.0        # pattern → image homography bound (px) of the first filter
METHODS = ("linear", "ray-point", "reprojection")


def pattern_matches(img: np.ndarray, pattern: np.ndarray):
    """(pattern px (N, 2), image px (N, 2)) of SIFT matches kept by the homography
    RANSAC, or None when fewer than 20 survive."""
    from core.errors import RaycalError
    from core.features import sift_matches
    try:
        src, dst, _ = sift_matches(pattern, img)
    except RaycalError:
        return None
    if len(src) < 20:
        return None
    _, mask = cv2.findHomography(src, dst, cv2.RANSAC, HOMOGRAPHY_PX)
    keep = mask.ravel() > 0 if mask is not None else np.zeros(len(src), bool)
    return (src[keep], dst[keep]) if keep.sum() >= 20 else None


def load_set(folder: Path):
    """{camera: {timestamp: (image path, pattern px, image px)}} and the image size."""
    pattern = cv2.imread(str(folder / "images" / "pattern_small.jpg"), cv2.IMREAD_GRAYSCALE)
    if pattern is None:
        raise SystemExit(f"no pattern image in {folder / 'images'}: give --data")
    views: dict = defaultdict(dict)
    size = None
    for p in sorted((folder / "images").glob("*-*.jpg")):
        cam, stamp = (int(s) for s in p.stem.split("-"))
        img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
        size = img.shape[::-1]
        m = pattern_matches(img, pattern)
        if m is not None:
            views[cam][stamp] = (p, *m)
    return views, size


def point_ids(views) -> dict:
    """Pattern pixel (rounded to 1e-3 px) → id: SIFT on one image is deterministic, so a
    pattern keypoint has one position in every match."""
    keys = {tuple(np.round(q, 3)) for cam in views.values() for _, src, _ in cam.values()
            for q in src}
    return {k: i for i, k in enumerate(sorted(keys))}


def match_set(cam_views: dict, ids: dict, size, skip=()):
    from core.matches import ImageMatches, MatchSet
    ms = MatchSet(image_size=tuple(size))
    for stamp, (p, src, dst) in cam_views.items():
        if stamp in skip:
            continue
        pid = np.array([ids[tuple(np.round(q, 3))] for q in src])
        _, first = np.unique(pid, return_index=True)      # one observation per keypoint
        ms.add_image(ImageMatches.new(str(stamp), dst[first], pid[first],
                                      np.column_stack([src[first], np.zeros(len(first))]),
                                      path=str(p)))
    return ms


def figures(P: np.ndarray, Q: np.ndarray) -> tuple[float, float]:
    """(relative distance error %, planarity % of the extent) of points P (N, 3) against
    pattern points Q (N, 3)."""
    from core.sfm.evaluate import planarity, relative_distance_error
    ok = np.isfinite(P).all(1)
    return relative_distance_error(P[ok], Q[ok]), planarity(P[ok])


def by_pattern_id(models, a, b, ids):
    """Tracks of the keypoints both views matched to the pattern, and their pattern points."""
    from core.sfm.reconstruct import Tracks
    rows = []
    for _, src, dst in (a, b):
        pid = np.array([ids[tuple(np.round(q, 3))] for q in src])
        u, first = np.unique(pid, return_index=True)
        rows.append(dict(zip(u, dst[first])))
    common = sorted(set(rows[0]) & set(rows[1]))
    inv = {v: k for k, v in ids.items()}
    Q = np.array([[*inv[i], 0.0] for i in common]).reshape(-1, 3)
    v = np.repeat([0, 1], len(common))
    px = np.array([rows[k][i] for k in (0, 1) for i in common]).reshape(-1, 2)
    return Tracks(v, np.tile(common, 2), px), Q


def _inside(px: np.ndarray, region: np.ndarray) -> np.ndarray:
    """(N,) bool: pixels px (N, 2) inside the convex hull of the pixels ``region``."""
    hull = cv2.convexHull(np.asarray(region, np.float32))
    return np.array([cv2.pointPolygonTest(hull, (float(u), float(v)), False) >= 0
                     for u, v in px])


def by_sift(models, a, b, ids):
    """Tracks of the two images' SIFT matches inside both pattern regions after the
    epipolar filter, the pattern points (by point id) of those image A also matched to
    the pattern, and a note on the counts."""
    from core.features import sift_matches
    from core.sfm.matching import filter_matches, tracks_from_pairs
    from core.sfm.reconstruct import Tracks
    grey = [cv2.imread(str(x[0]), cv2.IMREAD_GRAYSCALE) for x in (a, b)]
    src, dst, _ = sift_matches(*grey)
    on = _inside(src, a[2]) & _inside(dst, b[2])
    m, _ = filter_matches(models[0], models[1], src[on], dst[on])
    tracks = Tracks(*tracks_from_pairs([m]))
    known = {tuple(np.round(q, 3)): s for s, q in zip(a[1], a[2])}   # image px → pattern px
    Q = {}
    for p, px in zip(tracks.point[tracks.view == 0], tracks.pixel[tracks.view == 0]):
        s = known.get(tuple(np.round(px, 3)))
        if s is not None:
            Q[int(p)] = (*s, 0.0)
    return tracks, Q, f"{int(m.used().sum())}/{int(on.sum())} on the pattern of {len(src)}"


def run_pair(models, a, b, ids, how):
    from core.errors import RaycalError
    from core.sfm.reconstruct import reconstruct
    try:
        if how == "pattern id":
            tracks, Q = by_pattern_id(models, a, b, ids)
            note = f"{len(Q)} common"
        else:
            tracks, Qd, note = by_sift(models, a, b, ids)
        rec = reconstruct(models, tracks, ba="both")
    except RaycalError as e:
        return {"failed": str(e).splitlines()[0]}
    if how != "pattern id":
        sel = np.array([int(p) in Qd for p in rec.point_ids])
        if sel.sum() < 6:
            return {"failed": f"{int(sel.sum())} reconstructed points with a pattern match"}
        Q = np.array([Qd[int(p)] for p in rec.point_ids[sel]])
        note += f", {int(sel.sum())} with a pattern match"
    else:
        sel = np.ones(len(rec.point_ids), bool)
    out = {"note": note, "method": rec.motion.method}
    for m in METHODS:
        out[m] = figures(rec.points_of(m)[sel], Q) + (
            rec.bundles[m].iterations if m in rec.bundles else 0,)
    return out


def main():
    from core.calib.compare import calibrate
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="fisheye")
    ap.add_argument("--limit", type=int, default=0, help="the first N pairs per camera only")
    ap.add_argument("--step", type=int, default=2, help="pairs: images this many apart")
    ap.add_argument("--data", type=Path, default=DATA, help="the set's folder")
    a = ap.parse_args()
    views, size = load_set(a.data)
    ids = point_ids(views)
    print(f"\n## Random pattern, 5 static cameras, the pattern moved: pairs of one camera's "
          f"images {a.step} apart; {a.model} calibrated by Raycal without the pair's images\n")
    print("| camera | instants | matches | motion | method | BA it | distance error % "
          "| planarity % |")
    print("|---|---|---|---|---|---|---|---|")
    res, n_pairs = defaultdict(list), 0
    for c in sorted(views):
        stamps = sorted(views[c])
        pairs = [(s, stamps[i + a.step]) for i, s in enumerate(stamps[:-a.step])]
        for s0, s1 in pairs[:a.limit or None]:
            n_pairs += 1
            model = calibrate(match_set(views[c], ids, size, skip=(s0, s1)), a.model).model
            for how in ("pattern id", "SIFT"):
                r = run_pair([model, model], views[c][s0], views[c][s1], ids, how)
                name = f"| {c} | {s0}+{s1} |"
                if "failed" in r:
                    print(f"{name} {how}: failed ({r['failed']}) | – | – | – | – | – |")
                    continue
                for m in METHODS:
                    e, pl, it = r[m]
                    res[(how, m)].append((e, pl))
                    print(f"{name} {how}: {r['note']} | {r['method']} | {m} | {it} | {e:.2f} "
                          f"| {pl:.3f} |")
    print("\n| matches | method | pairs | median distance error % | median planarity % "
          "| pairs under 2 % |")
    print("|---|---|---|---|---|---|")
    for (how, m), v in res.items():
        v = np.array(v)
        print(f"| {how} | {m} | {len(v)}/{n_pairs} | {np.median(v[:, 0]):.2f} "
              f"| {np.median(v[:, 1]):.3f} | {int((v[:, 0] < 2).sum())} |")


if __name__ == "__main__":
    main()
