"""Render the "Mixed cameras" demo pair: a para-catadioptric and a perspective view of
three chessboards, with their correspondences.

    .venv/bin/python resources/demo/mixed/make_pair.py

Writes, next to this file: ``para.png`` (image 1, 800×600, para r = 230 px, centre
(400, 300)), ``persp.png`` (image 2, 640×480, f = 500 px), ``pairs.csv`` (``u1,v1,u2,v2,plane``:
the true corner pixels plus 0.25 px Gaussian noise, and a few wrong matches with
plane −1) and ``pair.json`` (camera kinds, true intrinsics, the board of each plane).
World frame = the para camera frame (mirror axis +z); the boards stand around its horizon;
the para image is black outside the mirror rim (radius 360 px).
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np

from core.epipolar.synthetic import look_at
from core.models.paracata import ParaCatadioptricModel
from core.models.pinhole import PinholeModel
from core.sim.render import BACKGROUND, facing_pose, render_board
from core.targets.targets import parse_target

HERE = Path(__file__).resolve().parent
PARA = ParaCatadioptricModel(r=230.0, x0=400.0, y0=300.0, image_size=(800, 600))
PERSP = PinholeModel(fx=500.0, fy=500.0, cx=319.5, cy=239.5, image_size=(640, 480))
PERSP_CENTER = np.array([-500.0, 0.0, 250.0])  # mm, like the boards
PERSP_TARGET = np.array([800.0, 0.0, 60.0])
# (target spec, direction from the para viewpoint, distance mm, tilt deg)
BOARDS = (("chessboard:8x5:50mm", (0.82, -0.57, 0.05), 800.0, (0.0, 20.0, 0.0)),
          ("chessboard:6x4:60mm", (1.0, 0.0, -0.15), 850.0, (20.0, 0.0, 0.0)),
          ("chessboard:7x4:45mm", (0.82, 0.57, 0.2), 800.0, (0.0, -25.0, 5.0)))
N_OUTLIERS = 8
NOISE_PX = 0.25
RIM_PX = 360.0  # radius of the mirror rim in the para image: black outside


def with_rim(img: np.ndarray) -> np.ndarray:
    h, w = img.shape
    vv, uu = np.mgrid[0:h, 0:w]
    return np.where(np.hypot(uu - PARA.x0, vv - PARA.y0) <= RIM_PX, img, 0).astype(np.uint8)


def compose(layers: list[np.ndarray]) -> np.ndarray:
    """Boards that do not overlap: each pixel from the layer that is not background there."""
    out = np.full(layers[0].shape, BACKGROUND, float)
    for img in layers:
        out = np.where(img != int(BACKGROUND), img, out)
    return np.clip(out, 0, 255).astype(np.uint8)


def main() -> None:
    rng = np.random.default_rng(7)
    R_p = look_at(PERSP_CENTER, PERSP_TARGET, up=(0.0, 0.0, 1.0))
    imgs1, imgs2, rows = [], [], []
    for k, (spec, direction, dist, tilt) in enumerate(BOARDS):
        board = parse_target(spec)
        R_b, t_b = facing_pose(board, direction, dist, tilt)
        i1, c1, _ = render_board(PARA, R_b, t_b, board, supersample=3)
        i2, c2, _ = render_board(PERSP, R_p @ R_b, R_p @ (t_b - PERSP_CENTER), board, supersample=3)
        imgs1.append(i1)
        imgs2.append(i2)
        ok = np.isfinite(c1).all(1) & np.isfinite(c2).all(1)
        rows += [(*a, *b, k) for a, b in zip(c1[ok], c2[ok])]
    a = np.array(rows, float)
    a[:, :4] += rng.normal(0.0, NOISE_PX, (len(a), 4))
    wrong = rng.choice(len(a), N_OUTLIERS, replace=False)
    bad = a[wrong].copy()
    bad[:, 2:4] = a[rng.permutation(wrong), 2:4] + rng.uniform(-60, 60, (N_OUTLIERS, 2))
    bad[:, 4] = -1
    a = np.vstack([a, bad])
    cv2.imwrite(str(HERE / "para.png"), with_rim(cv2.GaussianBlur(compose(imgs1), (0, 0), 0.6)))
    cv2.imwrite(str(HERE / "persp.png"), cv2.GaussianBlur(compose(imgs2), (0, 0), 0.6))
    with open(HERE / "pairs.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["u1", "v1", "u2", "v2", "plane"])
        for r in a:
            w.writerow([f"{r[0]:.3f}", f"{r[1]:.3f}", f"{r[2]:.3f}", f"{r[3]:.3f}", int(r[4])])
    info = {
        "title": "Para-catadioptric + perspective, three chessboards (simulated)",
        "images": ["para.png", "persp.png"], "cameras": ["para", "persp"],
        "correspondences": "pairs.csv", "noise_px": NOISE_PX,
        "truth": {"para": {"r": PARA.r, "x0": PARA.x0, "y0": PARA.y0, "rim_px": RIM_PX},
                  "persp": {"f": PERSP.fx, "cx": PERSP.cx, "cy": PERSP.cy}},
        "planes": {str(k): spec for k, (spec, *_r) in enumerate(BOARDS)},
        "made_by": "resources/demo/mixed/make_pair.py",
    }
    (HERE / "pair.json").write_text(json.dumps(info, indent=1) + "\n", "utf-8")
    print(f"{len(a)} correspondences ({N_OUTLIERS} wrong) -> {HERE}")


if __name__ == "__main__":
    main()
