"""Generic-model projection speed: points per second, and perspective view maps vs OpenCV.

    .venv/bin/python benchmarks/projection_speed.py [--points 20000] [--repeat 3]

Models: GenericModel fitted to simulated cameras on an 80×60 pixel grid (central: the
200° fisheye; axial: the sphere seen on its axis; non-central: the off-axis
hyperboloid). Points: half on calibrated rays at random depths ("seen"), half
random in a 20-unit box ("random", mostly not imaged). For each: ``model.project``
points per second (wall) and µs per point (process CPU, which a busy machine
inflates less), and the same for the reference measured in this run: the
finite-difference Levenberg–Marquardt search of ``search_project`` from the three
calibrated rays passing closest (the projection of GenericModel before its inverse
table), on a subset. The one-off set-up of the first projection (the inverse table)
is timed apart.

View maps: a generic model of a 1280×960 Kannala–Brandt fisheye (rays every 8 px),
a 90° pinhole view at 1280×720 looking ahead, 60° and 100° aside (the last reaches
past the calibrated area): ``perspective_map`` (uncached) against
``cv2.fisheye.initUndistortRectifyMap`` of the same size and rotation, best of
``--repeat``. Runs against any checkout (only public calls): put it on PYTHONPATH to
measure before and after. Prints markdown tables.
"""
from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np
from scipy.spatial import cKDTree

from core.models import FisheyeModel, GenericModel
from core.models.generic import search_project
from core.sim import camera_geometry, make_camera
from core.synth import PinholeView, perspective_map

CAMERAS = (("central", "fisheye"), ("axial", "spherical-axial"), ("noncentral", "hyperbolic-offaxis"))


def fit(camera, nu=80, nv=60) -> GenericModel:
    w, h = camera.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, nu), np.linspace(0, h - 1, nv))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = camera.unproject(px)
    ok = np.isfinite(d).all(axis=1)
    g = camera_geometry(camera)
    return GenericModel(px[ok], o[ok], d[ok], camera.image_size, kind=g["kind"], center=g.get("center"),
                        axis_point=g.get("axis_point"), axis_dir=g.get("axis_dir"))


def points(model, n, seed=0) -> tuple[np.ndarray, np.ndarray]:
    """(seen (n, 3) on calibrated rays, random (n, 3))."""
    rng = np.random.default_rng(seed)
    q = rng.uniform([0, 0], np.array(model.image_size) - 1.0, (4 * n, 2))
    q = q[model.in_area(q)][:n]
    o, d = model.unproject(q)
    return o + rng.uniform(0.5, 50, (len(q), 1)) * d, rng.uniform(-10, 10, (n, 3))


def old_search(model, X):
    """The finite-difference search from the three calibrated rays passing closest."""
    out = np.full((len(X), 2), np.nan)
    nodes = model.pixels[model.in_area(model.pixels)]
    o, d = model.unproject(nodes)
    ref = o.mean(axis=0) if model.kind != "central" else model.center
    u = (X - ref) / np.linalg.norm(X - ref, axis=1, keepdims=True)
    _, idx = cKDTree(d).query(u, k=12)
    w = X[:, None] - o[idx]
    err = np.linalg.norm(w / np.linalg.norm(w, axis=2, keepdims=True) - d[idx], axis=2)
    best = np.take_along_axis(idx, np.argsort(err, axis=1)[:, :3], axis=1)
    start = nodes[best] + 0.01 * (nodes.mean(axis=0) - nodes[best])
    for j in range(3):
        todo = np.flatnonzero(np.isnan(out[:, 0]))
        out[todo] = search_project(model.unproject, X[todo], start[todo, j], tol=model.project_tol)
    return out


def timed(fn, repeat=1):
    """(best wall s, best CPU s, result)."""
    best_w, best_c, out = np.inf, np.inf, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        best_w, best_c = min(best_w, time.perf_counter() - t0), min(best_c, time.process_time() - c0)
    return best_w, best_c, out


def projection_rows(n, repeat):
    rows = []
    for kind, cam_type in CAMERAS:
        model = fit(make_camera(cam_type))
        seen, rand = points(model, n)
        setup, _, _ = timed(lambda: model.project(seen[:10]))
        for label, X in (("seen", seen), ("random", rand)):
            w, c, px = timed(lambda: model.project(X), repeat)
            sub = X[: max(200, n // 20)]
            ow, oc, opx = timed(lambda: old_search(model, sub))
            both = np.isfinite(opx[:, 0]) & np.isfinite(px[: len(sub), 0])
            diff = float(np.abs(opx[both] - px[: len(sub)][both]).max()) if both.any() else np.nan
            rows.append((kind, label, len(X), setup, len(X) / w, 1e6 * c / len(X), len(sub) / ow,
                         1e6 * oc / len(sub), (1e6 * oc / len(sub)) / (1e6 * c / len(X)),
                         float(np.isfinite(px[:, 0]).mean()), diff))
    return rows


def view_rows(repeat):
    fe = FisheyeModel(fx=330.0, fy=331.0, cx=641.3, cy=478.2, k1=0.02, k2=-0.004, k3=0.0008,
                      k4=-0.0001, image_size=(1280, 960))
    uu, vv = np.meshgrid(np.arange(0, 1280, 8.0), np.arange(0, 960, 8.0))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = fe.unproject(px)
    k = np.isfinite(d).all(axis=1)
    generic = GenericModel(px[k], o[k], d[k], image_size=(1280, 960), kind="central", center=np.zeros(3))
    first, _, _ = timed(lambda: perspective_map(generic, PinholeView.make((64, 36), fov=90), cache=None))
    K, D = fe.camera_matrix(), fe.dist_coeffs()
    rows = []
    for yaw in (0, 60, 100):
        view = PinholeView.make((1280, 720), fov=90, yaw=yaw)
        gw, gc, table = timed(lambda: perspective_map(generic, view, cache=None), repeat)
        cw, cc, _ = timed(lambda: cv2.fisheye.initUndistortRectifyMap(
            K, D, view.rotation.T, view.K, (1280, 720), cv2.CV_32FC1), repeat)
        rows.append((yaw, 1e3 * gw, 1e3 * gc, 1e3 * cw, 1e3 * cc, gw / cw, gc / cc,
                     float(table.valid.mean())))
    return first, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores\n")
    print("| kind | points | n | set-up s | project pts/s | µs/pt CPU | FD search pts/s "
          "| FD µs/pt CPU | speed-up (CPU) | imaged | max Δ vs FD px |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in projection_rows(args.points, args.repeat):
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.2f} | {r[4]:,.0f} | {r[5]:.2f} | {r[6]:,.0f} "
              f"| {r[7]:.1f} | {r[8]:.1f}× | {r[9]:.2f} | {r[10]:.1e} |")
    first, rows = view_rows(args.repeat)
    print(f"\nGeneric fisheye model (1280×960, rays every 8 px): first view with set-up {first:.2f} s\n")
    print("| 1280×720 view | generic map ms | CPU ms | cv2.fisheye.initUndistortRectifyMap ms "
          "| CPU ms | ratio wall | ratio CPU | imaged fraction |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| yaw {r[0]}° | {r[1]:.1f} | {r[2]:.1f} | {r[3]:.1f} | {r[4]:.1f} | {r[5]:.2f}× "
              f"| {r[6]:.2f}× | {r[7]:.2f} |")
    print(f"\nload average {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
