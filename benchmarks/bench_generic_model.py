"""GenericModel: interpolation accuracy and speed vs the number of calibrated rays.

For each simulated camera and sampling density, build a GenericModel from the true
rays on a regular grid of pixels, then measure, against the true camera:
the ray angle error at 5000 random pixels of the calibrated area (median, max), the
build time (triangulation, gradients, first evaluation), ``unproject`` of 100k pixels
and ``project`` of 1000 points (round-trip error in px). Prints a markdown table.

    .venv/bin/python benchmarks/bench_generic_model.py
"""
from __future__ import annotations

import time

import numpy as np

from core.models import GenericModel
from core.sim import camera_geometry, make_camera


def fit(cam, nu, nv):
    w, h = cam.image_size
    uu, vv = np.meshgrid(np.linspace(0, w - 1, nu), np.linspace(0, h - 1, nv))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o, d = cam.unproject(px)
    ok = np.isfinite(d).all(axis=1)
    g = camera_geometry(cam)
    t0 = time.perf_counter()
    m = GenericModel(px[ok], o[ok], d[ok], cam.image_size, kind=g["kind"], center=g.get("center"),
                     axis_point=g.get("axis_point"), axis_dir=g.get("axis_dir"))
    m.unproject(px[ok][:1])
    return m, time.perf_counter() - t0


def main() -> None:
    rng = np.random.default_rng(0)
    rows = []
    for typ in ("fisheye", "spherical-axial", "hyperbolic-offaxis"):
        cam = make_camera(typ)
        for nu, nv in ((20, 15), (40, 30), (80, 60), (160, 120)):
            m, t_build = fit(cam, nu, nv)
            q = rng.uniform([0, 0], np.array(cam.image_size) - 1, (20000, 2))
            q = q[m.in_area(q)]
            _, d = m.unproject(q[:5000])
            _, dt = cam.unproject(q[:5000])
            ang = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d, dt), -1, 1)))
            big = np.resize(q, (100000, 2))
            t0 = time.perf_counter()
            m.unproject(big)
            t_unp = time.perf_counter() - t0
            o, d = m.unproject(q[:1000])
            X = o + rng.uniform(5, 30, (len(o), 1)) * d
            t0 = time.perf_counter()
            back = m.project(X)
            t_proj = time.perf_counter() - t0
            rows.append((typ, m.kind, len(m.pixels), np.median(ang), ang.max(), t_build, t_unp,
                         t_proj, np.nanmax(np.abs(back - q[:1000])), np.isnan(back).any(axis=1).sum()))
    print("| camera | kind | calibrated rays | median err ° | max err ° | build s "
          "| unproject 100k s | project 1000 s | round trip max px | project NaN |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.2e} | {r[4]:.2e} | {r[5]:.2f} | {r[6]:.2f} "
              f"| {r[7]:.2f} | {r[8]:.1e} | {r[9]} |")


if __name__ == "__main__":
    main()
