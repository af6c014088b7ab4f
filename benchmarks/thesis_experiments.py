"""The calibration experiments of the generic-imaging thesis (spec §12), rerun on the simulator.

Each experiment E1–E7, E11, E12 runs its "synthetic analogue" (spec §12) and prints a
markdown table with the thesis's figure beside ours (same metric, same units; "% scene"
is percent of the largest distance between calibration-grid points). E8–E10 (generic
SfM and self-calibration) are not built yet and are listed as skipped. A last table
checks that every noise-free run is exact.

Noise (spec §12): Gaussian, on the grid coordinates of the per-pixel matches, σ given
in each section's setup line as a fraction of the grid pitch (pitch = 1 target unit).

Run: .venv/bin/python benchmarks/thesis_experiments.py [--quick] [--only E1 E11 ...]
(full: about 80 s of CPU; --quick: about 25 s.)
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.distance import pdist
from scipy.spatial.transform import Rotation

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, _HERE)
sys.path.insert(0, os.path.join(_HERE, "..", "tests", "core"))
from calib_truth import facing_poses  # noqa: E402
from chain_scenes import errors as chain_errors  # noqa: E402

from core.calib import (axial_planar, build_pixel_table, central_planar, fit_rays,  # noqa: E402
                        noncentral_planar)
from core.calib.degeneracy import NULLITY_TOL, DegenerateConfiguration  # noqa: E402
from core.calib.linear_base import pixel_residuals  # noqa: E402
from core.calib.nullity import spectrum  # noqa: E402
from core.calib.pixels import collinear_table  # noqa: E402
from core.calib.ransac import ransac  # noqa: E402
from core.calib.rays import closest_point_to_lines, fit_central  # noqa: E402
from core.matches import ImageMatches, MatchSet  # noqa: E402
from core.models import GenericModel  # noqa: E402
from core.sim import (MultiPinholeCamera, look_at, make_camera, observe_dense,  # noqa: E402
                      planar_grid, rotation_about)

PITCH = 1.0                   # nominal grid pitch (target units) for the noise levels
SIGMA = 0.01 * PITCH          # default noise: 1 % of the pitch (spec §12: 0.1–1 %)


# --- report structure -------------------------------------------------------------------------
@dataclass
class Section:
    """One experiment's output: title, setup line, markdown tables, notes, exactness checks.

    tables: list of (caption, headers, rows); exact: list of (label, value) for the
    noise-free check table (value should be ~1e-9).
    """

    key: str
    title: str
    setup: str
    tables: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    exact: list = field(default_factory=list)
    seconds: float = 0.0


def fmt(x, digits=3) -> str:
    """Compact number formatting for the tables (str passes through)."""
    if isinstance(x, str):
        return x
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if x is None or not np.isfinite(x):
        return "—"
    if x != 0 and (abs(x) < 1e-3 or abs(x) >= 1e5):
        return f"{x:.1e}"
    return f"{x:.{digits}g}"


def render(sec: Section) -> str:
    out = [f"## {sec.key}. {sec.title}", "", f"*Setup:* {sec.setup}", ""]
    for caption, headers, rows in sec.tables:
        if caption:
            out += [caption, ""]
        out.append("| " + " | ".join(headers) + " |")
        out.append("|" + "---|" * len(headers))
        for r in rows:
            out.append("| " + " | ".join(fmt(v) for v in r) + " |")
        out.append("")
    out += [f"- {n}" for n in sec.notes]
    if sec.notes:
        out.append("")
    out.append(f"({sec.seconds:.1f} s)")
    out.append("")
    return "\n".join(out)


# --- small geometry helpers ---------------------------------------------------------------------
def rot_angle(Ra, Rb) -> float:
    """Angle (rad) of the relative rotation Ra Rbᵀ."""
    return float(np.linalg.norm(Rotation.from_matrix(Ra @ Rb.T).as_rotvec()))


def angle_rad(a, b) -> np.ndarray:
    """(N,) angles (rad) between direction rows a, b (atan2 form, accurate near 0)."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.einsum("ij,ij->i", a, b))


def scene_size(X: np.ndarray) -> float:
    """Largest distance between any two of the points X (N, 3)."""
    X = X[np.isfinite(X).all(axis=1)]
    try:
        X = X[ConvexHull(X).vertices]
    except (QhullError, ValueError):
        if len(X) > 3000:
            X = X[np.linspace(0, len(X) - 1, 3000).astype(int)]
    return float(pdist(X).max())


def posed(table, R, t, grids=None) -> np.ndarray:
    """All points of the grids of a PixelTable mapped by poses R (K,3,3), t (K,3)."""
    grids = range(len(R)) if grids is None else grids
    return np.vstack([table.Q[k][table.seen[k]] @ R[k].T + t[k] for k in grids])


def poses_along(m, ref, depths, tilt_deg, rng, jitter=1.0):
    """Grid poses centred at ref + depth·m, the printed side facing back along m, tilted."""
    m = m / np.linalg.norm(m)
    R, t = [], []
    for dep in depths:
        perp = np.cross(m, rng.normal(size=3))
        perp /= np.linalg.norm(perp)
        n = -(rotation_about(perp, np.radians(rng.uniform(*tilt_deg))) @ m)
        x = np.cross(rng.normal(size=3), n)
        x /= np.linalg.norm(x)
        R.append(np.column_stack([x, np.cross(n, x), n]))
        t.append(ref + dep * m + jitter * rng.uniform(-1, 1, 3))
    return np.array(R), np.array(t)


def lattice(size, n_u, n_v, margin=4.0) -> np.ndarray:
    w, h = size
    u, v = np.meshgrid(np.linspace(margin, w - 1 - margin, n_u),
                       np.linspace(margin, h - 1 - margin, n_v))
    return np.column_stack([u.ravel(), v.ravel()])


@dataclass
class Dense:
    """Per-pixel matches of planar grids and their truth in the grid-0 frame."""

    table: object
    R: np.ndarray             # (K,3,3) true poses, grid-0 frame
    t: np.ndarray
    o: np.ndarray             # (P,3) true rays of table.pixels, grid-0 frame
    d: np.ndarray
    cam: object
    R_cam: np.ndarray         # true poses, camera frame
    t_cam: np.ndarray
    scene: float              # % scene denominator (largest grid-point distance)

    def centre_in_grid0(self, c):
        return self.R_cam[0].T @ (np.asarray(c, float) - self.t_cam[0])


def dense(cam, R, t, pixels, half, noise=0.0, seed=0) -> Dense:
    """Dense (per-pixel) observations of square grids of half-size ``half`` (scalar or
    per grid) at poses R, t (camera frame) and the grid-0-frame truth."""
    halves = np.broadcast_to(np.asarray(half, float), (len(R),))
    grids = []
    for k in range(len(R)):
        h = float(halves[k])
        sc = observe_dense(cam, pixels, R[k:k + 1], t[k:k + 1], noise=noise, seed=seed + 7 * k,
                           extent=(-h, -h, h, h))
        im = sc.matches["grid00"]
        grids.append((f"grid{k:02d}", im.pixels, im.points))
    table = build_pixel_table(grids, mode="exact")
    R0, t0 = R[0], t[0]
    Rg = np.array([R0.T @ Rk for Rk in R])
    tg = np.array([R0.T @ (tk - t0) for tk in t])
    o, d = cam.unproject(table.pixels)
    size = scene_size(posed(table, Rg, tg))
    return Dense(table, Rg, tg, (o - t0) @ R0, d @ R0, cam, R, t, size)


def dense_matchset(cam, R, t, pixels, half, noise=0.0, seed=0) -> MatchSet:
    """The same observations as :func:`dense`, as a MatchSet for the complete calibration."""
    ms = MatchSet(image_size=tuple(cam.image_size))
    sc = observe_dense(cam, pixels, R, t, noise=noise, seed=seed, extent=(-half, -half, half, half))
    for iid in sc.image_ids():
        im = sc.matches[iid]
        if len(im):
            ms.add_image(ImageMatches.new(iid, im.pixels, im.point_ids, im.points))
    return ms


def linear_errors(res, D: Dense, ps, kind):
    """(max rotation error rad, max translation error % scene, ray angle RMS rad, rays) of a
    LinearResult on grids 0..2 against the truth, over the common pixels ps."""
    rot = max(rot_angle(res.R[k], D.R[k]) for k in range(1, len(res.R)))
    tr = max(np.linalg.norm(res.t[k] - D.t[k]) for k in range(1, len(res.t))) / D.scene * 100
    axis = None if res.axis_point is None else (res.axis_point, res.axis_dir)
    o, d, _ = fit_rays(D.table, res.R, res.t, kind, center=res.center, axis=axis,
                       grids=list(range(len(res.R))))
    a = angle_rad(d[ps], D.d[ps])
    return rot, tr, float(np.sqrt(np.mean(a ** 2))), o, d


# --- the per-camera plane-based (Zhang) baseline of E1 / E4 --------------------------------------
def zhang_per_tile(cam, table, grids):
    """Per-camera pinhole calibration (core.calib.parametric, OpenCV-initialised Zhang +
    reprojection BA) of each tile of a MultiPinholeCamera from the same per-pixel matches.

    Returns per tile: (R (K,3,3), t (K,3) poses in the grid-0 frame, centre (3,) grid-0
    frame)."""
    from core.calib.parametric import calibrate_parametric

    tile = cam.tile_of(table.pixels)
    out = []
    for j, (u0, v0, w, h) in enumerate(cam.tiles):
        ms = MatchSet(image_size=(w, h))
        for k in grids:
            m = table.seen[k] & (tile == j)
            ms.add_image(ImageMatches.new(f"g{k}", table.pixels[m] - [u0, v0], np.flatnonzero(m),
                                          table.Q[k, m]))
        cal = calibrate_parametric(ms, "pinhole", image_size=(w, h))
        Rc = np.array([cal.pose(f"g{k}")[0] for k in grids])
        tc = np.array([cal.pose(f"g{k}")[1] for k in grids])
        R0, t0 = Rc[0], tc[0]
        Rg = np.array([R0.T @ Rk for Rk in Rc])
        tg = np.array([R0.T @ (tk - t0) for tk in tc])
        out.append((Rg, tg, -R0.T @ t0))
    return out


def centroid_of_grid(table, k) -> np.ndarray:
    return table.Q[k][table.seen[k]].mean(axis=0)


def rig_compare(table, R_gen, t_gen, centres_gen, zhang, scene):
    """E1 / E4 metrics of each camera: R2, R3 (rad), t2, t3, centre (% scene)."""
    rows = []
    for j, (Rz, tz, cz) in enumerate(zhang):
        r = [j + 1]
        for k in (1, 2):
            r.append(rot_angle(R_gen[k], Rz[k]))
        for k in (1, 2):
            c = centroid_of_grid(table, k)
            r.append(np.linalg.norm((R_gen[k] @ c + t_gen[k]) - (Rz[k] @ c + tz[k])) / scene * 100)
        r.append(np.linalg.norm(centres_gen[j] - cz) / scene * 100)
        rows.append(r)
    return rows


def tile_centres(cam, pixels, o, d):
    """Least-squares point of the rays of each tile (ray clustering, E1 / E4)."""
    tile = cam.tile_of(pixels)
    ok = np.isfinite(d).all(axis=1)
    return [closest_point_to_lines(o[ok & (tile == j)], d[ok & (tile == j)])
            for j in range(len(cam.tiles))]


# --- E1 -----------------------------------------------------------------------------------------
THESIS_E1 = [(1, 0.0117, 0.0359, 0.56, 3.04, 2.78), (2, 0.0149, 0.0085, 0.44, 2.80, 2.17),
             (3, 0.0088, 0.0249, 0.53, 2.59, 1.16)]


def rig_scene(cam, seed, n_side, noise, depths=(12.0, 17.0, 23.0)):
    rng = np.random.default_rng(seed)
    R, t, _ = facing_poses(cam, 3, rng, depths=depths, tilt_deg=(20.0, 40.0))
    px = lattice(cam.image_size, n_side, int(n_side * 0.75))
    return dense(cam, R, t, px, 12.0, noise=noise, seed=seed)


def e1(quick=False, sigma=SIGMA) -> Section:
    n_side = 30 if quick else 48
    sec = Section("E1", "Non-central calibration of a 3-camera rig (thesis §4.3.2, Table 4.5)",
                  "simulator `rig` (3 pinholes, non-collinear centres, tiles of a 640×480 "
                  "image), "
                  f"3 planar grids 24×24 units at 12–23 units, per-pixel matches on a "
                  f"{n_side}×{int(n_side * 0.75)} lattice, σ = {sigma / PITCH:.1%} pitch on the "
                  "grid coordinates; `noncentral_planar` (§2.3) vs per-camera plane-based "
                  "pinhole calibration (`calibrate_parametric(…, \"pinhole\")` per tile); grid 1 "
                  "fixes the frame in both.")
    cam = make_camera("rig", seed=0)
    out = {}
    for tag, s in (("noisy", sigma), ("exact", 0.0)):
        D = rig_scene(cam, 0, n_side, s)
        ps = D.table.common([0, 1, 2])
        res = noncentral_planar(*D.table.Q[[0, 1, 2]][:, ps])
        rot, tr, ang, o, d = linear_errors(res, D, ps, "noncentral")
        cg = tile_centres(cam, D.table.pixels[ps], o[ps], d[ps])
        zh = zhang_per_tile(cam, D.table, [0, 1, 2])
        rows = rig_compare(D.table, res.R, res.t, cg, zh, D.scene)
        true_c = [D.centre_in_grid0(c) for c in cam.centers]
        cerr = max(np.linalg.norm(c - tc) for c, tc in zip(cg, true_c)) / D.scene * 100
        out[tag] = (rows, rot, tr, ang, cerr, len(ps), D.scene)
    rows, rot, tr, ang, cerr, n, scene = out["noisy"]
    tab = []
    for th, ours in zip(THESIS_E1, rows):
        tab.append([th[0]] + [v for pair in zip(th[1:], ours[1:]) for v in pair])
    hdr = ["camera"] + [f"{m} {w}" for m in ("R₂ (rad)", "R₃ (rad)", "t₂ (% scene)",
                                              "t₃ (% scene)", "centre (% scene)")
                        for w in ("thesis", "ours")]
    sec.tables.append(("Generic (non-central, linear) vs per-camera plane-based calibration:",
                       hdr, tab))
    sec.tables.append(("Both against the ground truth (ours only):",
                       ["σ (pitch)", "common pixels", "scene (units)", "max rot. err (rad)",
                        "max t err (% scene)", "ray angle RMS (rad)", "max centre err (% scene)"],
                       [[sigma / PITCH, n, scene, rot, tr, ang, cerr],
                        [0.0, out["exact"][5], out["exact"][6]] + list(out["exact"][1:5])]))
    ex_rows = out["exact"][0]
    sec.exact += [("E1 generic vs truth: max rotation error (rad)", out["exact"][1]),
                  ("E1 generic vs truth: max translation error (% scene)", out["exact"][2]),
                  ("E1 generic vs truth: ray angle RMS (rad)", out["exact"][3]),
                  ("E1 generic vs truth: max centre error (% scene)", out["exact"][4]),
                  ("E1 generic vs plane-based: largest table entry",
                   max(max(r[1:]) for r in ex_rows))]
    sec.notes.append("Thesis figures are from real images (noise and detection error of a "
                     "real rig); ours scale with the chosen σ — the comparison is of metric and "
                     "order of magnitude, not of the exact values.")
    sec.notes.append("Noise-free, the generic side is exact to ~1e-13; the generic-vs-plane-based "
                     "entries stop at ~1e-7, the convergence of the plane-based baseline "
                     "(OpenCV start + reprojection BA with free distortion).")
    return sec


# --- E2 -----------------------------------------------------------------------------------------
def synth_straightness(model, cam, rng, n_lines=12, n_pts=40):
    """RMS deviation from straightness (% of segment length) of 3D segments seen by the
    true camera and perspective-synthesised from ``model``'s ray directions (a virtual
    pinhole at the centre, camera frame)."""
    w, h = cam.image_size
    devs = []
    tries = 0
    while len(devs) < n_lines and tries < 50 * n_lines:
        tries += 1
        p = np.array([[rng.uniform(0.15, 0.85) * w, rng.uniform(0.15, 0.85) * h]])
        o, d = cam.unproject(p)
        if not np.isfinite(d).all():
            continue
        mid = o[0] + 10.0 * d[0]
        e = np.cross(d[0], rng.normal(size=3))
        e /= np.linalg.norm(e)
        X = mid + np.linspace(-2.5, 2.5, n_pts)[:, None] * e
        px = cam.project(X)
        ok = np.isfinite(px).all(axis=1)
        if ok.sum() < n_pts * 0.8:
            continue
        _, dm = model.unproject(px[ok])
        good = np.isfinite(dm).all(axis=1)
        if good.sum() < n_pts * 0.8:
            continue
        dm = dm[good]
        Rv = look_at(np.zeros(3), dm.mean(axis=0))
        loc = dm @ Rv
        if (loc[:, 2] <= 0.2).any():
            continue
        q = loc[:, :2] / loc[:, 2:3]
        c = q - q.mean(axis=0)
        vt = np.linalg.svd(c, full_matrices=False)[2]
        resid = c @ vt[1]
        length = np.ptp(c @ vt[0])
        devs.append(np.sqrt(np.mean(resid ** 2)) / length * 100)
    return float(np.sqrt(np.mean(np.square(devs)))) if devs else float("nan")


def e2_run(typ, quick, sigma, seed=0):
    opts = {"fov_deg": 180.0, "k1": 0.0} if typ == "fisheye" else {}
    cam = make_camera(typ, seed=seed, **opts)
    rng = np.random.default_rng(seed)
    w, h = cam.image_size
    m = cam.unproject(np.array([[0.5 * w, 0.5 * h]]))[1][0]
    base = 8.0
    R, t = poses_along(m, np.zeros(3), [base * f for f in (1, 2, 4)], (20.0, 50.0), rng, jitter=0.3)
    n = 24 if quick else 40
    px = lattice(cam.image_size, n, int(n * 0.75), margin=10)
    D = dense(cam, R, t, px, [base * f / 2 * 1.6 for f in (1, 2, 4)], noise=sigma, seed=seed)
    res = central_planar(list(D.table.Q))
    ps = D.table.common([0, 1, 2])
    rot, tr, ang, o, d = linear_errors(res, D, np.flatnonzero(D.table.seen.any(axis=0)), "central")
    cen = np.linalg.norm(res.center - D.centre_in_grid0(np.zeros(3))) / D.scene * 100
    s = res.singular_values / res.singular_values[0]
    has = np.isfinite(d).all(axis=1)
    # the calibrated model, expressed in the camera frame for the synthesis
    R0, t0 = D.R_cam[0], D.t_cam[0]
    oc, dc = o[has] @ R0.T + t0, d[has] @ R0.T
    cc = R0 @ res.center + t0
    model = GenericModel(pixels=D.table.pixels[has], origins=oc, directions=dc, kind="central",
                         image_size=tuple(cam.image_size), center=cc)
    ot, dt = cam.unproject(D.table.pixels[has])
    truth = GenericModel(pixels=D.table.pixels[has], origins=ot, directions=dt, kind="central",
                         image_size=tuple(cam.image_size), center=np.zeros(3))
    st = synth_straightness(model, cam, np.random.default_rng(seed + 1))
    st0 = synth_straightness(truth, cam, np.random.default_rng(seed + 1))
    return dict(rays=int(has.sum()), common=len(ps), ang=ang, cen=cen, rot=rot, tr=tr,
                gap=float(s[-1] / s[-2]), nullity=res.nullity, straight=st, straight0=st0)


def e2(quick=False, sigma=SIGMA) -> Section:
    sec = Section("E2", "Central calibration, pinhole and fisheye, 3 grids of different sizes "
                  "(thesis §5.4)",
                  "simulator `pinhole` (mild Brown distortion) and `fisheye` with fov 180°, "
                  "k1 = 0 (equidistant); 3 grids of sides 1×, 2×, 4× (12.8, 25.6, 51.2 units) "
                  "at "
                  "distances 1×, 2×, 4× (8, 16, 32 units), tilts 20–50°; per-pixel matches, "
                  f"σ = {sigma / PITCH:.1%} pitch; `central_planar` (§3.3) + rays through the "
                  "centre (§3.4). Straightness: 12 random 3D segments, imaged by the true "
                  "camera, perspective-synthesised through the calibrated rays (interpolated "
                  "between calibrated pixels).")
    rows, exact = [], []
    for typ in ("pinhole", "fisheye"):
        r = e2_run(typ, quick, sigma)
        z = e2_run(typ, quick, 0.0)
        rows.append([typ, "stable (singular-value analysis)", f"{r['nullity']} / {r['gap']:.1e}",
                     r["rays"], r["ang"], r["cen"], r["rot"], r["tr"], r["straight"],
                     r["straight0"]])
        exact += [(f"E2 {typ}: ray angle RMS (rad)", z["ang"]),
                  (f"E2 {typ}: centre error (% scene)", z["cen"]),
                  (f"E2 {typ}: max rotation error (rad)", z["rot"]),
                  (f"E2 {typ}: max translation error (% scene)", z["tr"])]
    sec.tables.append(("", ["camera", "thesis", "ours: nullity / s_min/s_next", "rays",
                            "ray angle RMS (rad)", "centre err (% scene)", "max rot. err (rad)",
                            "max t err (% scene)", "straightness (% length)",
                            "straightness, true rays (% length)"], rows))
    sec.exact += exact
    sec.notes += ["Thesis: qualitative (stable solutions; house right angle 89.5° by ray "
                  "intersection with E from 8 correspondences) — the reconstruction part is "
                  "SfM (E8) and is not run here.",
                  "The 'true rays' column is the synthesis with the exact rays at the same "
                  "calibrated pixels: the floor set by interpolating between calibrated pixels."]
    return sec


# --- E3 -----------------------------------------------------------------------------------------
class SphereComposite:
    """A spherical mirror (radius 1, centre at the origin) seen by a perspective camera
    (left half of the image: core.sim ``spherical`` with its pinhole ``offaxis`` rad off the
    cap axis, 3 units away) and by an orthographic camera along the cap axis (right half).

    Duck-types the two members observe_dense uses (image_size, unproject)."""

    def __init__(self, offaxis_deg: float, size=(640, 480)):
        w, h = size
        self.image_size = (w, h)
        self.half = w // 2
        self.persp = make_camera("spherical", image_size=(self.half, h), offaxis_deg=offaxis_deg)
        self.rim = np.radians(55.0)
        self.scale = 2 * np.sin(self.rim) / (0.96 * h)

    def unproject(self, pixels):
        p = np.asarray(pixels, float)
        o = np.full((len(p), 3), np.nan)
        d = np.full((len(p), 3), np.nan)
        left = p[:, 0] < self.half - 0.5
        if left.any():
            o[left], d[left] = self.persp.unproject(p[left])
        right = ~left & (p[:, 0] <= self.image_size[0] - 0.5)
        if right.any():
            q = p[right]
            x = (q[:, 0] - self.half - (self.half - 1) / 2) * self.scale
            y = (q[:, 1] - (self.image_size[1] - 1) / 2) * self.scale
            r2 = x * x + y * y
            hit = r2 < np.sin(self.rim) ** 2
            M = np.column_stack([x, y, -np.sqrt(np.maximum(1 - r2, 0))])
            v = np.array([0.0, 0.0, 1.0])
            r = v - 2 * (M @ v)[:, None] * M
            oo = np.where(hit[:, None], M, np.nan)
            dd = np.where(hit[:, None], r / np.linalg.norm(r, axis=1, keepdims=True), np.nan)
            o[right], d[right] = oo, dd
        return o, d


def e3_camera(config: str, disparity: float):
    """The E3 camera of configuration a/b/c at a given disparity (target units)."""
    if config == "a":
        return SphereComposite(np.degrees(np.arcsin(min(disparity / 3.0, 1.0))))
    if config == "b":
        a, b = 5.0, 2.5
        c = np.hypot(a, b)
        # pinhole 5 units below the mirror tip on the axis, then moved across it
        return make_camera("hyperbolic-offaxis", a=a, b=b, rim=5.0,
                           offset=(disparity, 0.0, c + a - 5.0))
    f = 320 / 2 / np.tan(np.radians(30.0))
    centres = ((-40.0, 0.0, 0.0), (0.0, 0.0, 0.0), (40.0, disparity, 0.0))
    w = 640 // 3
    intr = tuple((f / 1.5, f / 1.5, (w - 1) / 2, 239.5) for _ in range(3))
    tiles = tuple((j * w, 0, w, 480) for j in range(3))
    rots = tuple(tuple(np.eye(3).ravel()) for _ in range(3))
    return MultiPinholeCamera(intr, centres, rots, tiles, (640, 480))


def e3_poses(config, cam, rng):
    if config == "c":
        return poses_along(np.array([0.0, 0.0, 1.0]), np.zeros(3), (300.0, 420.0, 560.0),
                           (15.0, 35.0), rng, jitter=20.0), 500.0
    px = lattice(cam.image_size, 24, 18)
    _, d = cam.unproject(px)
    m = np.nanmean(d, axis=0)
    return poses_along(m, np.zeros(3), (4.0, 6.0, 8.5), (15.0, 35.0), rng, jitter=0.3), 14.0


def e3(quick=False) -> Section:
    disp = {"a": (0.0, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2), "b": (0.0, 1e-4, 1e-3, 3e-3, 1e-2, 5e-2),
            "c": (0.0, 1e-3, 1e-2, 0.1, 0.5, 2.0)}
    if quick:
        disp = {k: v[:1] + v[2:5:2] for k, v in disp.items()}
    n_side = 30 if quick else 48
    sec = Section("E3", "Axial calibration in simulation vs disparity (thesis §6.6.1, Fig. 6.3d)",
                  "no noise; `axial_planar` (§4.4 with the completion) on 3 per-pixel planar "
                  "grids "
                  f"({n_side}×{int(n_side * 0.75)} lattice); mean angle between true and "
                  "reconstructed rays (rays forced to meet the recovered axis). (a) sphere r = 1, "
                  "perspective camera 3 units from its centre (left half) + orthographic camera "
                  "along the cap axis (right half), disparity = distance of the perspective centre "
                  "from the orthographic axis; (b) hyperbolic mirror, semi-axes a = 5, b = 2.5 "
                  "(axis lengths 10 and 5), pinhole 5 units from the tip, moved off the axis by "
                  "the disparity; (c) tri-stereo, centres 40 apart, 3rd centre moved off the line "
                  "by the disparity.")
    rows = []
    for config in ("a", "b", "c"):
        for dis in disp[config]:
            cam = e3_camera(config, dis)
            rng = np.random.default_rng(3)
            (R, t), half = e3_poses(config, cam, rng)
            px = lattice(cam.image_size, n_side, int(n_side * 0.75))
            D = dense(cam, R, t, px, half)
            ps = D.table.common([0, 1, 2])
            try:
                res = axial_planar(*D.table.Q[[0, 1, 2]][:, ps])
                d = linear_errors(res, D, ps, "axial")[4]
                a = angle_rad(d[ps], D.d[ps])
                mean = float(np.nanmean(a))
                note = "; ".join(w for w in res.warnings if "fit" in w)[:80]
            except (DegenerateConfiguration, ValueError) as e:
                mean, note = float("nan"), f"refused: {str(e)[:80]}"
            rows.append([config, dis, len(ps),
                         "0" if dis == 0 else "> 0, grows with disparity", mean, note])
            if dis == 0:
                sec.exact.append((f"E3 ({config}) disparity 0: mean ray angle error (rad)", mean))
    sec.tables.append(("", ["config", "disparity (units)", "common pixels", "thesis (rad)",
                            "ours: mean ray angle error (rad)", "library note"], rows))
    sec.notes.append("Thesis curves are not tabulated: only 'exactly 0 at disparity 0, growing "
                     "with it' can be compared.")
    return sec


# --- E4 -----------------------------------------------------------------------------------------
THESIS_E4 = [(1, 0.0438, 0.0342, 0.46, 0.75, 3.35), (2, 0.0603, 0.0491, 0.37, 0.61, 1.96)]


def axial_ransac(D: Dense, ps, threshold, seed=0):
    """The axial planar solver inside RANSAC over 12-pixel samples (thesis §6.6: 12 rays),
    scored by the per-pixel ray–point distance."""
    Qs = [D.table.Q[k][ps] for k in range(3)]

    def fit(idx):
        return axial_planar(*[Q[idx] for Q in Qs])

    def resid(res):
        return pixel_residuals("axial", Qs, res.R, res.t, axis=(res.axis_point, res.axis_dir))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        inl = ransac(len(ps), 12, fit, resid, threshold, seed=seed, max_iters=300)[1]
    return fit(np.flatnonzero(inl)), inl


def e4(quick=False, sigma=0.1 * SIGMA) -> Section:
    from core.calib.chain import calibrate_generic

    n_side = 30 if quick else 48
    sec = Section("E4", "Axial calibration of a stereo rig (thesis §6.6.2, Tables 6.5, 6.6)",
                  "simulator `stereo` (baseline 1, two tiles), 3 planar grids 24×24 units at "
                  f"5–10 units, per-pixel matches ({n_side}×{int(n_side * 0.75)} lattice), "
                  f"σ = {sigma / PITCH:.1%} pitch; `axial_planar` in RANSAC over 12-pixel "
                  "samples (LO; inlier bound 3 × the median residual of the all-pixel fit) "
                  "reported beside the all-pixel solution used for the tables; rays fitted "
                  "freely ('before the axis') and through the axis "
                  "('after'), axis points clustered into the two centres, then the axial bundle "
                  "adjustment (`calibrate_generic(…, \"axial\")`, reference grid 1); baseline: "
                  "per-camera plane-based calibration.")
    cam = make_camera("stereo", seed=0)
    out = {}
    for tag, s in (("noisy", sigma), ("exact", 0.0)):
        D = rig_scene(cam, 1, n_side, s, depths=(5.0, 7.0, 10.0))
        ps = D.table.common([0, 1, 2])
        # the linear axial solution on all common pixels (no outliers are planted) ...
        res = axial_planar(*D.table.Q[[0, 1, 2]][:, ps])
        r_all = pixel_residuals("axial", [D.table.Q[k][ps] for k in range(3)], res.R, res.t,
                                axis=(res.axis_point, res.axis_dir))
        # ... and inside RANSAC over 12-pixel samples (inlier bound: 3 × the median residual
        # of the all-pixel fit, as the 12-pixel fits amplify the noise far beyond σ)
        try:
            rres, inl = axial_ransac(D, ps, threshold=max(3 * float(np.median(r_all)), 1e-9))
            tile = cam.tile_of(D.table.pixels[ps])
            ransac = dict(inl=float(inl.mean()),
                          share=[float(inl[tile == j].mean()) for j in range(2)],
                          rot=max(rot_angle(rres.R[k], D.R[k]) for k in (1, 2)))
        except DegenerateConfiguration as e:
            ransac = dict(inl=float("nan"), share=[float("nan")] * 2, rot=float("nan"),
                          fail=str(e)[:80])
        psi = ps
        Qs = [D.table.Q[k][psi] for k in range(3)]
        # RMS over every point of the rays fitted freely / through the axis / the centres
        X = np.stack([Q @ res.R[k].T + res.t[k] for k, Q in enumerate(Qs)], axis=1)

        def rms_points(o, d):
            w_ = X - o[:, None, :]
            r = w_ - np.einsum("pki,pi->pk", w_, d)[..., None] * d[:, None, :]
            return float(np.sqrt(np.mean(np.sum(r ** 2, axis=-1))))

        from core.calib.rays import fit_axial, fit_lines
        o1, d1, _ = fit_lines(X, ref=np.full(3, np.nan))
        o2, d2, _ = fit_axial(X, res.axis_point, res.axis_dir)
        # cluster the rays' axis points into two centres (1D, by the largest gap)
        s_ax = (o2 - res.axis_point) @ res.axis_dir
        order = np.sort(s_ax)
        cut = order[int(np.argmax(np.diff(order)))] if len(order) > 1 else order[0]
        groups = (s_ax <= cut, s_ax > cut)
        cents = [res.axis_point + np.mean(s_ax[g]) * res.axis_dir for g in groups]
        o3, d3 = np.empty_like(o2), np.empty_like(d2)
        for g, c in zip(groups, cents):
            d3[g], _ = fit_central(X[g], c)
            o3[g] = c
        ms = MatchSet(image_size=tuple(cam.image_size))
        for k in range(3):
            m = D.table.seen[k]
            ms.add_image(ImageMatches.new(f"grid{k:02d}", D.table.pixels[m], np.flatnonzero(m),
                                          D.table.Q[k, m]))
        cal = calibrate_generic(ms, "axial", image_size=tuple(cam.image_size), reference="grid00",
                                pixel_mode="exact", robust=False)
        Rb = np.array([cal.pose(f"grid{k:02d}")[0] for k in range(3)])
        tb = np.array([cal.pose(f"grid{k:02d}")[1] for k in range(3)])
        mdl = cal.model
        cg = tile_centres(cam, mdl.pixels, mdl.origins, mdl.directions)
        zh = zhang_per_tile(cam, D.table, [0, 1, 2])
        rows = rig_compare(D.table, Rb, tb, cg, zh, D.scene)
        out[tag] = dict(n=len(psi), before=rms_points(o1, d1) / D.scene * 100,
                        after=rms_points(o2, d2) / D.scene * 100,
                        clustered=rms_points(o3, d3) / D.scene * 100,
                        ba=cal.ray_point_rms() / D.scene * 100, rows=rows,
                        rot_lin=max(rot_angle(res.R[k], D.R[k]) for k in (1, 2)),
                        rot_ba=max(rot_angle(Rb[k], D.R[k]) for k in (1, 2)),
                        ransac=ransac)
    r = out["noisy"]
    sec.tables.append(("Table 6.5 (ray–point RMS, % scene):",
                       ["images", "rays thesis", "rays ours", "points thesis", "points ours",
                        "before axis thesis", "before axis ours", "after axis thesis",
                        "after axis ours"],
                       [[3, 481, r["n"], "3×481", f"3×{r['n']}", 0.04, r["before"], 0.07,
                         r["after"]]]))
    rs = r["ransac"]
    sec.tables.append(("Further steps (ours): ray–point RMS, % scene, and pose errors:",
                       ["after axis", "rays through 2 clustered centres", "after axial BA",
                        "max rot. err linear (rad)", "max rot. err BA (rad)",
                        "RANSAC inlier fraction (cam 1 / cam 2)", "RANSAC max rot. err (rad)"],
                       [[r["after"], r["clustered"], r["ba"], r["rot_lin"], r["rot_ba"],
                         f"{fmt(rs['inl'])} ({fmt(rs['share'][0])} / {fmt(rs['share'][1])})",
                         rs["rot"]]]))
    tab = []
    for th, ours in zip(THESIS_E4, r["rows"]):
        tab.append([th[0]] + [v for pair in zip(th[1:], ours[1:]) for v in pair])
    hdr = ["camera"] + [f"{m} {w}" for m in ("R₂ (rad)", "R₃ (rad)", "t₂ (% scene)",
                                              "t₃ (% scene)", "centre (% scene)")
                        for w in ("thesis", "ours")]
    sec.tables.append(("Table 6.6 (axial generic after BA vs per-camera plane-based):", hdr, tab))
    z = out["exact"]
    sec.exact += [("E4 RMS before axis (% scene)", z["before"]),
                  ("E4 RMS after axis (% scene)", z["after"]),
                  ("E4 RMS after axial BA (% scene)", z["ba"]),
                  ("E4 max rotation error, linear (rad)", z["rot_lin"]),
                  ("E4 max rotation error, after BA (rad)", z["rot_ba"]),
                  ("E4 generic vs plane-based: largest Table 6.6 entry",
                   max(max(x[1:]) for x in z["rows"]))]
    sec.notes.append("As in the thesis the RMS rises once the axis is imposed (the free line "
                     "fit absorbs noise).")
    if not rs["inl"] >= 0.9:
        sec.notes.append("RANSAC over 12-pixel samples does not reach the all-pixel solution here: "
                         "the minimal fits of this nearly central rig amplify the noise, and the "
                         "consensus (LO, 3 rounds) stays at the fraction shown, spread evenly "
                         "over both cameras, with a worse pose; as no outliers are planted, the "
                         "tables use the all-pixel solution.")
    far = []
    for s in (SIGMA, 0.1 * SIGMA):
        D = rig_scene(cam, 1, n_side, s)                 # grids at 12–23 units
        ps = D.table.common([0, 1, 2])
        try:
            res = axial_planar(*D.table.Q[[0, 1, 2]][:, ps])
            far.append(f"σ = {s / PITCH:.1%}: max rotation error "
                       f"{max(rot_angle(res.R[k], D.R[k]) for k in (1, 2)):.2g} rad")
        except ValueError as e:
            far.append(f"σ = {s / PITCH:.1%}: refused ({str(e)[:60]})")
    sec.notes.append("Noise level: the linear axial solver is fragile on this nearly central rig "
                     "(baseline 1); with the grids at 12–23 units as in E1: " + "; ".join(far)
                     + ". Hence σ = 0.1 % pitch and grids at 5–10 units in this section.")
    return sec


# --- E5 / E6 / E7: complete calibration of many grids ------------------------------------------
@dataclass
class ChainScene:
    typ: str
    cam: object
    ms: MatchSet
    truth: dict
    scene: float
    pixels: np.ndarray
    half: float


def cover_poses(cam, K, half, rng, overlap=3.0, tilt=(0.0, 30.0)):
    """K grid poses spread over the whole field of ``cam``, overlapping their neighbours.

    Centre pixels by farthest-point sampling of the pixels that have rays; each grid sits on
    its pixel's ray, at the distance where its angular size is ``overlap`` × the angle to
    the nearest other centre ray (so that neighbouring grids share pixels for chaining)."""
    px = lattice(cam.image_size, 48, 36)
    o, d = cam.unproject(px)
    ok = np.isfinite(d).all(axis=1)
    px, o, d = px[ok], o[ok], d[ok]
    sel = [int(np.argmin(np.linalg.norm(px - px.mean(axis=0), axis=1)))]
    dist = np.linalg.norm(px - px[sel[0]], axis=1)
    while len(sel) < K:
        j = int(np.argmax(dist))
        sel.append(j)
        dist = np.minimum(dist, np.linalg.norm(px - px[j], axis=1))
    Rs, ts = [], []
    for j in sel:
        others = [i for i in sel if i != j]
        ang = angle_rad(np.repeat(d[j:j + 1], len(others), 0), d[others]).min()
        D = float(np.clip(half / np.tan(min(overlap * ang, 2.6) / 2), 2.0, 30.0))
        R, t = poses_along(d[j], o[j], [D], tilt, rng, jitter=0.1 * half)
        Rs.append(R[0])
        ts.append(t[0])
    return np.array(Rs), np.array(ts)


def chain_scene(typ, K, seed, step, sigma, half=5.0) -> ChainScene:
    """K grids (2·half units square, pitch 1) over the camera's field (3 grids: one
    direction, 12–23 units away, like E1), per-pixel matches on a ``step``-px lattice."""
    cam = make_camera(typ, seed=seed)
    rng = np.random.default_rng(seed)
    if K == 3:
        half = 12.0
        R, t, _ = facing_poses(cam, 3, rng, depths=(12.0, 17.0, 23.0), tilt_deg=(20.0, 40.0))
    else:
        R, t = cover_poses(cam, K, half, rng)
    _, pts = planar_grid(int(2 * half) + 1, int(2 * half) + 1, PITCH)
    pts = pts - np.array([half, half, 0.0])
    w, h = cam.image_size
    uu, vv = np.meshgrid(np.arange(step / 2, w, step), np.arange(step / 2, h, step))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    ms = dense_matchset(cam, R, t, px, half, noise=sigma, seed=seed)
    X = np.vstack([pts @ R[k].T + t[k] for k in range(K)])
    return ChainScene(typ, cam, ms, {"R": R, "t": t, "camera": cam}, scene_size(X), px, half)


def run_chain(sc: ChainScene, kind: str, robust: bool = False):
    from core.calib.chain import calibrate_generic

    t0 = time.perf_counter()
    try:
        cal = calibrate_generic(sc.ms, kind, image_size=tuple(sc.cam.image_size), robust=robust)
    except ValueError as e:
        return None, f"failed: {str(e)[:90]}", time.perf_counter() - t0
    return cal, "", time.perf_counter() - t0


THESIS_E6 = [("Pinhole", "C", 3, 217, 651, 0.04), ("Fisheye", "C", 23, 508, 2314, 0.12),
             ("Fisheye", "NC", 23, 342, 1712, 0.10), ("Spherical catadioptric", "C", 24, 380,
                                                       1441, 2.94),
             ("Spherical catadioptric", "NC", 24, 447, 1726, 0.37),
             ("Hyperbolic catadioptric", "C", 24, 293, 1020, 0.40),
             ("Hyperbolic catadioptric", "NC", 24, 190, 821, 0.34),
             ("Multi-camera rig", "NC", 3, 1156, 3468, 0.69), ("Eye + pinhole (?)", "C", 3, 29,
                                                              57, 0.98)]
SIM_OF = {"Pinhole": "pinhole", "Fisheye": "fisheye", "Spherical catadioptric": "spherical",
          "Hyperbolic catadioptric": "hyperbolic-offaxis", "Multi-camera rig": "rig"}


CHAIN_K = {False: 20, True: 10}         # grids of the many-grid scenes (full / quick)
CHAIN_STEP = {False: 14, True: 20}      # pixel lattice step (px)


def chain_scenes(quick, sigma):
    """The scenes of E5–E7 (cached per run)."""
    K, step = CHAIN_K[quick], CHAIN_STEP[quick]
    return {
        "pinhole": chain_scene("pinhole", 3, 0, step, sigma),
        "fisheye": chain_scene("fisheye", K, 0, step, sigma),
        "spherical": chain_scene("spherical", K, 0, step, sigma),
        "hyperbolic-offaxis": chain_scene("hyperbolic-offaxis", K, 0, step, sigma),
        "rig": chain_scene("rig", 3, 0, step, sigma),
    }


def e6(quick=False, sigma=SIGMA, cache=None) -> Section:
    scenes = chain_scenes(quick, sigma) if cache is None else cache["scenes"]
    K = len(scenes["fisheye"].ms.ids())
    sec = Section("E6", "Complete calibration of many cameras (thesis §7.5, Table 7.3)",
                  f"per-pixel matches of 10×10-unit grids on a lattice, σ = {sigma / PITCH:.1%} "
                  f"pitch; pinhole and rig: 3 grids; fisheye (200°), spherical mirror (r = 1, "
                  f"pinhole 3 units away) and hyperbolic mirror with the pinhole slightly off "
                  f"the focus: {K} grids spread over the whole field, each overlapping its "
                  "neighbours, chained; "
                  "`calibrate_generic` (linear start, pose chaining, ray–point and "
                  "reprojection-weighted BA; robust=False, as no outliers are planted); "
                  "RMS = ray–point RMS after BA, % scene.")
    rows, cals = [], {}
    for name, kind, im, rays, pts, rms in THESIS_E6:
        typ = SIM_OF.get(name)
        if typ is None:
            rows.append([name, kind, im, "—", rays, "—", pts, "—", rms, "not simulated", ""])
            continue
        sc = scenes[typ]
        cal, msg, secs = run_chain(sc, "central" if kind == "C" else "noncentral")
        cals[(typ, kind)] = cal
        if cal is None:
            rows.append([name, kind, im, len(sc.ms.ids()), rays, "—", pts, "—", rms, "—",
                         msg])
            continue
        err = chain_errors(cal, sc.ms, sc.truth)
        rows.append([name, kind, im, len(cal.image_ids), rays, cal.info["n_rays"], pts,
                     cal.n_observations(), rms, cal.ray_point_rms() / sc.scene * 100,
                     f"{cal.info.get('pipeline', '')}; ray angle err median "
                     f"{np.median(err['angle']):.2g}°, RMS "
                     f"{np.sqrt(np.mean(err['angle'] ** 2)):.2g}°; "
                     f"{secs:.0f} s"])
    sec.tables.append(("", ["camera", "model", "images thesis", "images ours", "rays thesis",
                            "rays ours", "points thesis", "points ours", "RMS thesis (% scene)",
                            "RMS ours (% scene)", "ours: pipeline, ray angle error, time"], rows))
    cal_r, msg, _ = run_chain(scenes["fisheye"], "noncentral", robust=True)
    if cal_r is None:
        sec.notes.append(f"Fisheye NC with robust=True: {msg}")
    else:
        sec.notes.append(f"Fisheye NC with robust=True (outlier rejection on, no outliers "
                         f"planted): {cal_r.n_outliers()} of "
                         f"{cal_r.n_outliers() + cal_r.n_observations()} observations flagged "
                         "— hence robust=False above.")
    sec.notes += ["Expected pattern (thesis): C ≈ NC for the fisheye and the near-focus "
                  "hyperbolic mirror, C ≫ NC for the spherical mirror.",
                  "NC always has the lower residual (it can overfit, spec §5.7); its ray "
                  "directions are worse where a pixel's points lie close together (see the "
                  "ray angle errors and E7).",
                  "The eye + pinhole set-up has no simulator analogue."]
    if cache is not None:
        cache["cals"] = cals
    return sec


def circle_fit_rms(P: np.ndarray) -> float:
    """RMS 3D distance of points P (N, 3) from their least-squares circle (plane fit, then
    algebraic circle fit in the plane, then distances to that circle)."""
    c = P.mean(axis=0)
    _, _, vt = np.linalg.svd(P - c)
    e1, e2, n = vt
    x, y = (P - c) @ e1, (P - c) @ e2
    A = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(A, x * x + y * y, rcond=None)
    cx, cy = sol[:2]
    r = np.sqrt(sol[2] + cx * cx + cy * cy)
    z = (P - c) @ n
    rad = np.hypot(x - cx, y - cy) - r
    return float(np.sqrt(np.mean(rad ** 2 + z ** 2)))


def turntable_centres(sc: ChainScene, n: int = 3, min_px: float = 120.0) -> np.ndarray:
    """(n, 2) pixels seen by the most grids, at least ``min_px`` apart (turntable centres)."""
    cnt = {}
    for iid in sc.ms.ids():
        for p in np.round(sc.ms[iid].pixels, 6):
            cnt[tuple(p)] = cnt.get(tuple(p), 0) + 1
    ranked = sorted(cnt, key=lambda p: -cnt[p])
    out = []
    for p in ranked:
        if all(np.hypot(p[0] - q[0], p[1] - q[1]) >= min_px for q in out):
            out.append(p)
        if len(out) == n:
            break
    return np.array(out)


def turntable(sc: ChainScene, cals: dict, n_pos: int, sigma: float, seed=0, n_tables=3):
    """Circle-fit RMS (% scene) of turntable trajectories posed with the C and NC models,
    pooled over ``n_tables`` turntables centred on well-covered directions."""
    from core.calib.compare import pose_with_frozen_model

    cam = sc.cam
    _, pts = planar_grid(11, 11, PITCH)
    pts = pts - np.array([5.0, 5.0, 0.0])
    sq = {"C": [], "NC": []}
    posed_n = {"C": 0, "NC": 0}
    for c_px in turntable_centres(sc, n_tables):
        o, d = cam.unproject(c_px[None])
        o, d = o[0], d[0]
        centre = o + 11.0 * d
        R0 = look_at(centre, o)                     # its z (the grid normal) toward the camera
        axis = R0[:, 1]                             # the turntable axis: parallel to the grid
        pivot = centre - 2.0 * R0[:, 2]             # ... 2 units behind it
        Rs, ts = [], []
        for th in np.radians(np.linspace(-30.0, 30.0, n_pos)):
            Q = rotation_about(axis, th)
            Rs.append(Q @ R0)
            ts.append(Q @ (centre - pivot) + pivot)
        Rs, ts = np.array(Rs), np.array(ts)
        scene = scene_size(np.vstack([pts @ Rk.T + tk for Rk, tk in zip(Rs, ts)]))
        for kind in ("C", "NC"):
            cal = cals.get((sc.typ, kind))
            if cal is None:
                continue
            mdl = cal.model
            obs = observe_dense(cam, mdl.pixels, Rs, ts, noise=sigma, seed=seed,
                                extent=(-sc.half, -sc.half, sc.half, sc.half))
            traj = []
            for iid in obs.image_ids():
                im = obs.matches[iid]
                if len(im) < 12:
                    continue
                try:
                    R, t = pose_with_frozen_model(mdl, im.pixels, im.points)
                except ValueError:
                    continue
                traj.append(pts @ R.T + t)
            if len(traj) < 4:
                continue
            T = np.stack(traj, axis=1)                  # (points, positions, 3)
            sq[kind] += [(circle_fit_rms(T[i]) / scene * 100) ** 2 for i in range(len(T))]
            posed_n[kind] += len(traj)
    out = {k: float(np.sqrt(np.mean(v))) if v else float("nan") for k, v in sq.items()}
    out.update(C_n=posed_n["C"], NC_n=posed_n["NC"])
    return out


THESIS_E7 = [("Fisheye", "fisheye", 14, 0.64, 0.49), ("Spherical", "spherical", 19, 2.40, 1.60),
             ("Hyperbolic", "hyperbolic-offaxis", 12, 0.81, 1.17)]


def e7(quick=False, sigma=SIGMA, cache=None) -> Section:
    sec = Section("E7", "Turntable validation of central vs non-central (thesis §7.5, Table 7.4)",
                  "the C and NC calibrations of E6; 3 turntables (centred on the 3 best-covered "
                  "directions, ≥ 120 px apart), each a grid rotating ±30° about an axis "
                  "parallel to it, 2 units behind it, per-pixel matches at the "
                  f"calibrated pixels with σ = {sigma / PITCH:.1%} pitch, each position posed "
                  "with the frozen model (`pose_with_frozen_model`), a least-squares circle "
                  "fitted to each grid point's trajectory; RMS of the circle fits, % scene "
                  "(turntable grid points).")
    if cache is None or "cals" not in cache:
        cache = {"scenes": chain_scenes(quick, sigma)} if cache is None else cache
        e6(quick, sigma, cache)
    rows = []
    for name, typ, n, c_th, nc_th in THESIS_E7:
        sc = cache["scenes"][typ]
        r = turntable(sc, cache["cals"], n, sigma)
        rows.append([name, n, f"3 × {n} ({r['C_n']} / {r['NC_n']})", c_th, r["C"], nc_th,
                     r["NC"]])
        if typ == "fisheye" and "exact_fisheye" in cache:
            cz = turntable(sc, cache["exact_fisheye"], n, 0.0)
            sec.exact.append(("E7 fisheye, noise-free C model: circle-fit RMS (% scene)", cz["C"]))
    sec.tables.append(("", ["camera", "grids thesis", "grids ours (posed C / NC)",
                            "central thesis",
                            "central ours", "non-central thesis", "non-central ours"], rows))
    sec.notes.append("Thesis: NC better for fisheye and spherical, C better for the hyperbolic "
                     "camera (the text's remark is misplaced, spec [!]).")
    return sec


def e5_run(sc: ChainScene):
    """Axial linear alone on the best-overlapping triple, then the complete axial pipeline."""
    from core.calib.chain import calibrate_generic, overlap_matrix

    grids = [(iid, *sc.ms[iid].active()) for iid in sc.ms.ids()]
    table = build_pixel_table(grids, mode="exact")
    ov = overlap_matrix(table.seen)
    np.fill_diagonal(ov, 0)
    i, j = np.unravel_index(np.argmax(ov), ov.shape)
    score = np.minimum(ov[i], ov[j]).astype(float)
    score[[i, j]] = -1
    trip = [int(i), int(j), int(np.argmax(score))]
    ps = table.common(trip)
    try:
        lin = axial_planar(*table.Q[trip][:, ps])
        sv = lin.singular_values / lin.singular_values[0]
        lin_txt = f"nullity {lin.nullity}, s_min/s_next {sv[-1] / sv[-2]:.2g} ({len(ps)} px)"
    except ValueError as e:
        lin_txt = f"refused ({len(ps)} px): {str(e)[:70]}"
    try:
        cal = calibrate_generic(sc.ms, "axial", image_size=tuple(sc.cam.image_size), robust=False)
    except ValueError as e:
        return dict(lin=lin_txt, fail=str(e)[:90])
    err = chain_errors(cal, sc.ms, sc.truth)
    mdl = cal.model
    ref = sc.ms.ids().index(cal.image_ids[0])
    R0 = sc.truth["R"][ref]
    true_dir = R0.T @ sc.cam.axis_dir
    ad = np.asarray(mdl.axis_dir, float)
    ax_err = float(np.arccos(min(1.0, abs(ad @ true_dir))))
    lam = (mdl.origins - mdl.axis_point) @ ad
    return dict(lin=lin_txt, pipeline=cal.info.get("pipeline", ""), ax=ax_err,
                seg=float(np.ptp(lam)) / sc.scene * 100,
                ang=float(np.radians(np.sqrt(np.mean(err["angle"] ** 2)))),
                rms=cal.ray_point_rms() / sc.scene * 100, n=len(cal.image_ids),
                rays=cal.info["n_rays"])


def e5(quick=False, sigma=SIGMA, cache=None) -> Section:
    sec = Section("E5", "Spherical catadioptric camera, axial (thesis §6.6.3)",
                  "simulator `spherical` (axial: sphere r = 1, pinhole 3 radii away, 10° off the "
                  f"cap axis), {CHAIN_K[quick]} grids over the field as in E6, per-pixel matches, "
                  "σ = 0, 0.1 % and 1 % pitch; (1) `axial_planar` alone on the best-overlapping "
                  "triple; (2) `calibrate_generic(…, \"axial\")`, which detects the "
                  "ill-conditioning and runs the §5.6 pipeline (central start, central chaining, "
                  "axis fit to the freed rays, axial BA).")
    rows = []
    for s in (0.0, 0.1 * sigma, sigma):
        sc = None
        if cache and s == sigma:
            sc = cache.get("scenes", {}).get("spherical")
        if sc is None:
            sc = chain_scene("spherical", CHAIN_K[quick], 0, CHAIN_STEP[quick], s)
        r = e5_run(sc)
        if "fail" in r:
            rows.append([s / PITCH, r["lin"], f"failed: {r['fail']}"] + ["—"] * 5)
            continue
        rows.append([s / PITCH, r["lin"], r["pipeline"], r["seg"], r["ax"], r["ang"], r["rms"],
                     f"{r['n']} / {r['rays']}"])
        if s == 0:
            sec.exact += [("E5 noise-free: axis direction error (rad)", r["ax"]),
                          ("E5 noise-free: ray angle RMS (rad)", r["ang"])]
    sec.tables.append(("", ["σ (pitch)", "axial linear alone (3 grids)", "pipeline chosen",
                            "axis-point segment (% scene)", "axis direction err (rad)",
                            "ray angle RMS (rad)", "ray–point RMS (% scene)", "grids / rays"],
                       rows))
    sec.notes.append("Thesis (qualitative): the axis points concentrate in a small segment, the "
                     "camera is close to central and the axial algorithm alone is not robust; "
                     "central initialisation, pose chaining and axial BA are used instead.")
    return sec


# --- E11 ----------------------------------------------------------------------------------------
def min_pixels(system: str, kind: str, planar: bool, ng: int, target: int, top=80) -> int:
    """Smallest number of pixels for which ``system`` reaches nullity ``target`` (1 = unique)
    on noise-free data of camera ``kind``."""
    from calib_truth import make_truth

    tr = make_truth(kind, K=ng, n=top, planar=planar, seed=5)
    for P in range(2, top + 1):
        s = spectrum(system, [tr.Q[k][:P] for k in range(ng)])
        if int(np.sum(s <= NULLITY_TOL)) <= target:
            return P
    return -1


def min_pixels_solver(solver, kind, planar, ng, top=40, as_list=False) -> int:
    """Smallest number of pixels for which a linear solver recovers the poses exactly."""
    from calib_truth import make_truth, pose_errors

    tr = make_truth(kind, K=ng, n=top, planar=planar, seed=5)
    for P in range(3, top + 1):
        try:
            Qs = [tr.Q[k][:P] for k in range(ng)]
            res = solver(Qs) if as_list else solver(*Qs)
        except (DegenerateConfiguration, ValueError, np.linalg.LinAlgError):
            continue
        rot, trn = pose_errors(res.R, res.t, tr.R, tr.t)
        if rot < 1e-6 and trn < 1e-6:
            return P
    return -1


def e11(quick=False) -> Section:
    from core.calib.linear_noncentral import noncentral_3d

    sec = Section("E11", "Linear-system rank behaviour (thesis Table A.1) and minimum pixel counts",
                  "noise-free synthetic per-pixel data (tests/core/calib_truth.py) of each class; "
                  "nullity = number of singular values ≤ 1e-8·s₀ of the normalised design "
                  "matrix. Nullity table: `benchmarks/linear_calibration.py` (printed below); "
                  "minimum counts: the smallest pixel count at which the system's nullity "
                  "reaches 1 / the solver recovers the poses exactly.")
    rows = [
        ["2D NC (2D camera)", 12, "—", "2D cameras not implemented"],
        ["3D NC, 3D grid (joint V,W, 53 col.)", 29,
         min_pixels("noncentral_3d", "noncentral", False, 3, 1), "design nullity 1"],
        ["3D NC, 3D grid (`noncentral_3d` exact)", 29,
         min_pixels_solver(noncentral_3d, "noncentral", False, 3), "solver (guard: 27)"],
        ["3D NC planar, joint (23 col.)", 11,
         min_pixels("noncentral_planar", "noncentral", True, 3, 1), "design nullity 1"],
        ["3D NC planar (`noncentral_planar` exact)", 11,
         min_pixels_solver(noncentral_planar, "noncentral", True, 3), "solver"],
        ["2D central", 6, "—", "2D cameras not implemented"],
        ["central planar (per homography)", 4,
         min_pixels_solver(central_planar, "central", True, 3, as_list=True),
         "solver, 3 grids (guard: 4)"],
        ["central 3D grid (V,W, 20 col.)", 10,
         min_pixels("central_3d", "central", False, 2, 1), "design nullity 1"],
        ["axial planar (triplets)", 12,
         min_pixels_solver(axial_planar, "axial", True, 3), "solver (guard: 12)"],
        ["generalised E (17 / 26)", "17 (26)", "—", "SfM (E8) not built yet"],
    ]
    sec.tables.append(("Minimum pixel counts:", ["system", "thesis", "ours", "how measured"],
                       rows))
    sec.notes.append("Nullities (thesis Table A.1 / spec §5.7 in the 'reference' column) — "
                     "printed by `linear_calibration.nullity_table()` right after this section.")
    return sec


# --- E12 ----------------------------------------------------------------------------------------
def e12(quick=False, noise_px=0.1) -> Section:
    from core.sim import observe_sparse

    sec = Section("E12", "Interpolation of sparse grid points, effect on perspective synthesis "
                  "(thesis Fig. 4.4)",
                  "chessboard corners (14×10, pitch 1) of 3 grids seen by the simulator "
                  f"`pinhole` and `fisheye`, σ = {noise_px} px on the corners and noise-free; "
                  "per-pixel target points interpolated (`build_pixel_table(mode=\"interpolate\")`,"
                  " order 1: 4-point homography; order 2: with the quadratic correction), "
                  "`central_planar`, rays through the centre; a 4th grid not used in the "
                  "calibration is perspective-synthesised through the calibrated rays and the "
                  "straightness RMS of its rows and columns measured (% of line length).")
    from calib_truth import facing_poses as fp

    rows = []
    for typ in ("pinhole", "fisheye"):
        cam = make_camera(typ, seed=2)
        rng = np.random.default_rng(2)
        ids, pts = planar_grid(14, 10, 1.0)
        pts = pts - np.array([6.5, 4.5, 0.0])
        R, t, _ = fp(cam, 4, rng, depths=(9.0, 12.0, 15.0, 11.0))
        for sig in (0.0, noise_px):
            sc = observe_sparse(cam, ids, pts, R, t, noise_px=sig, seed=4)
            grids = [(i, sc.matches[i].pixels, sc.matches[i].points) for i in sc.image_ids()[:3]]
            held = sc.matches[sc.image_ids()[3]]
            vals = []
            # order 1, order 2, and order 2 collinearity-regularised (spec §6: 3 rounds of
            # re-interpolation + recalibration)
            for order, rounds in ((1, 0), (2, 0), (2, 3)):
                tab = build_pixel_table(grids, mode="interpolate", order=order)
                try:
                    res = central_planar(list(tab.Q))
                    for _ in range(rounds):
                        tab = collinear_table(tab, grids, res.center, res.R, res.t)
                        res = central_planar(list(tab.Q))
                except ValueError as e:
                    vals.append(f"failed: {str(e)[:40]}")
                    continue
                o, d, _ = fit_rays(tab, res.R, res.t, "central", center=res.center)
                has = np.isfinite(d).all(axis=1)
                mdl = GenericModel(pixels=tab.pixels[has], origins=o[has], directions=d[has],
                                   kind="central", image_size=tuple(cam.image_size),
                                   center=res.center)
                vals.append(grid_line_straightness(mdl, held.pixels, held.point_ids, 14, 10))
            # the floor: the exact rays at the same calibrated pixels
            ot, dt = cam.unproject(tab.pixels[has])
            truth = GenericModel(pixels=tab.pixels[has], origins=ot, directions=dt, kind="central",
                                 image_size=tuple(cam.image_size), center=np.zeros(3))
            floor = grid_line_straightness(truth, held.pixels, held.point_ids, 14, 10)
            rows.append([typ, sig, "much straighter with collinearity", vals[0], vals[1],
                         vals[2], floor])
    sec.tables.append(("", ["camera", "σ (px)", "thesis", "ours: order 1 (homography)",
                            "ours: order 2 (quadratic)", "ours: with collinearity",
                            "floor: exact rays (% length)"], rows))
    sec.notes += ["'With collinearity': `core.calib.pixels.collinear_table` (spec §6, global "
                  "collinearity for central cameras): the interpolated points re-derived from "
                  "the centre and a direction field fitted over the features of all grids, "
                  "3 rounds with recalibration. The local (non-central) variant is not built.",
                  "Straightness is in % of the synthesised line's length; noise-free runs are not "
                  "exact here by construction (the interpolation error is what is measured)."]
    return sec


def grid_line_straightness(model, pixels, point_ids, cols, rows_) -> float:
    """RMS deviation (% of length) of the rows and columns of a held-out grid, synthesised
    as a perspective view through ``model``'s rays (virtual pinhole at the centre)."""
    d = model.unproject(pixels)[1]
    ok = np.isfinite(d).all(axis=1)
    if ok.sum() < 10:
        return float("nan")
    c = np.asarray(model.center, float)
    Rv = look_at(c, c + d[ok].mean(axis=0))
    loc = d @ Rv
    q = loc[:, :2] / loc[:, 2:3]
    r_id, c_id = point_ids // cols, point_ids % cols
    devs = []
    for lines, n_need in ((r_id, 5), (c_id, 4)):
        for v in np.unique(lines):
            m = ok & (lines == v)
            if m.sum() < n_need:
                continue
            p = q[m] - q[m].mean(axis=0)
            _, _, vt = np.linalg.svd(p, full_matrices=False)
            devs.append(np.sqrt(np.mean((p @ vt[1]) ** 2)) / np.ptp(p @ vt[0]) * 100)
    return float(np.sqrt(np.mean(np.square(devs)))) if devs else float("nan")


# --- main ---------------------------------------------------------------------------------------
SKIPPED = ("E8 (generic SfM), E9 (self-calibration from rotations and a translation) and E10 "
           "(radially symmetric self-calibration) are skipped: generic structure from motion and "
           "self-calibration are not built yet.")


def run_all(quick=False, only=None):
    cache = {}
    sections = []
    plan = [("E1", lambda: e1(quick)), ("E2", lambda: e2(quick)), ("E3", lambda: e3(quick)),
            ("E4", lambda: e4(quick)),
            ("E6", lambda: e6(quick, cache=cache)), ("E5", lambda: e5(quick, cache=cache)),
            ("E7", lambda: e7(quick, cache=cache)), ("E11", lambda: e11(quick)),
            ("E12", lambda: e12(quick))]
    for key, fn in plan:
        if only and key not in only:
            continue
        if key in ("E5", "E6", "E7") and "scenes" not in cache:
            cache["scenes"] = chain_scenes(quick, SIGMA)
            if key != "E5":
                fz = chain_scene("fisheye", CHAIN_K[quick], 0, CHAIN_STEP[quick], 0.0)
                cz, _, _ = run_chain(fz, "central")
                cache["exact_fisheye"] = {("fisheye", "C"): cz}
                if cz is not None:
                    err = chain_errors(cz, fz.ms, fz.truth)
                    cache["exact_rows"] = [("E6 fisheye C, noise-free: ray angle RMS (rad)",
                                            float(np.radians(np.sqrt(np.mean(err["angle"] ** 2))))),
                                           ("E6 fisheye C, noise-free: ray–point RMS (% scene)",
                                            cz.ray_point_rms() / fz.scene * 100)]
        t0 = time.perf_counter()
        sec = fn()
        sec.seconds = time.perf_counter() - t0
        if key == "E6":
            sec.exact += cache.get("exact_rows", [])
        sections.append(sec)
        print(render(sec), flush=True)
        if key == "E11":
            from linear_calibration import nullity_table
            nullity_table()
    print("## E8–E10\n\n" + SKIPPED + "\n")
    print("## Noise-free exactness check (should be ~1e-9)\n")
    print("| check | value | exact (≤ 1e-6) |")
    print("|---|---|---|")
    for sec in sections:
        for label, val in sec.exact:
            ok = "yes" if np.isfinite(val) and abs(val) <= 1e-6 else "**no**"
            print(f"| {label} | {val:.1e} | {ok} |")
    print()
    return sections


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a fast smoke run)")
    ap.add_argument("--only", nargs="*", help="experiments to run, e.g. E1 E11")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    print(f"# Thesis experiments on the simulator{' (quick)' if a.quick else ''}\n")
    run_all(a.quick, set(a.only) if a.only else None)
    print(f"Total time: {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
