"""Raycal's unified model against OpenCV's ``cv2.omnidir`` on the same corners (issue #13).

For each catadioptric set of ../shared/data (board from its README): detect the
chessboard with Raycal once, save the corners to an .npz, and fit

* ``cv2.omnidir.calibrate`` — flags as a user would give them: default (skew fitted)
  and ``CALIB_FIX_SKEW``; criteria 200 iterations, ε 1e-8 — in a separate process whose
  ``PYTHONPATH`` holds opencv-contrib (so it cannot shadow the project's cv2);
* Raycal's unified model (``calibrate_parametric(..., "unified", weighted=False)``:
  unweighted, omnidir's objective) on the images omnidir kept (its initialisation drops
  the boards it cannot pose), and on every image.

RMS is the same figure on both sides: √(Σ‖e‖²/N) over the points of the images used,
per-point Euclidean, not per coordinate (omnidir's returned value, from
``estimateUncertainties``; recomputed here from its parameters with
``cv2.omnidir.projectPoints`` as a check). ``ratio`` = Raycal / omnidir default.

The contrib module, once, for this benchmark only (same version as the project's cv2)::

    python3 -m pip install --target /tmp/omnidir-pkgs \\
        opencv-contrib-python-headless==$(python -c "import cv2; print(cv2.__version__)").*

    python benchmarks/omnidir_reference.py --omnidir-path /tmp/omnidir-pkgs [--sets a,b]

Without ``--omnidir-path`` (or when opencv-contrib is not importable there) the
omnidir columns are n/a and a line says why.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from core.calib.parametric import calibrate_parametric
from core.targets import detect_images, parse_target
from core.targets.imageio import IMAGE_SUFFIXES

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
if not DATA.is_dir():                  # a worktree elsewhere
    DATA = Path("/work/shared/data")
SETS = {"ccalib_omnidir_catadioptric": "chessboard:9x6:1",      # boards: the sets' READMEs
        "ocamcalib_kaidan_catadioptric": "chessboard:11x7:1",
        "ocamcalib_mei_catadioptric": "chessboard:8x6:1"}
FLAGS = {"default": 0, "FIX_SKEW": 2}     # cv2.omnidir.CALIB_FIX_SKEW = 2

# one cv2.omnidir.calibrate of corners.npz with flags argv[2]: prints JSON
OMNIDIR_SCRIPT = r"""
import json, sys
import numpy as np
try:
    import cv2
    cv2.omnidir
except (ImportError, AttributeError) as e:
    print(json.dumps({"unavailable": f"{type(e).__name__}: {e}"})); sys.exit()
z = np.load(sys.argv[1]); flags = int(sys.argv[2])
n, size = int(z["n"]), tuple(int(v) for v in z["size"])
objs = [z[f"obj{k}"].reshape(-1, 1, 3) for k in range(n)]
imgs = [z[f"img{k}"].reshape(-1, 1, 2) for k in range(n)]
crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-8)
try:
    rms, K, xi, D, rv, tv, idx = cv2.omnidir.calibrate(objs, imgs, size, None, None, None,
                                                       flags, crit)
except cv2.error as e:
    print(json.dumps({"error": str(e).strip().splitlines()[-1]})); sys.exit()
idx = [int(k) for k in np.ravel(idx)]
xi = float(np.ravel(xi)[0])
e = np.concatenate([np.linalg.norm(cv2.omnidir.projectPoints(objs[k], rv[j], tv[j], K, xi, D)[0]
                                   .reshape(-1, 2) - imgs[k].reshape(-1, 2), axis=1)
                    for j, k in enumerate(idx)])
print(json.dumps({"rms": float(rms), "rms_check": float(np.sqrt(np.mean(e ** 2))), "idx": idx,
                  "xi": xi, "fx": float(K[0, 0]), "skew": float(K[0, 1])}))
"""


def detect(name: str):
    folder = DATA / name / "images"
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    return detect_images(paths, parse_target(SETS[name])), len(paths)


def corners_npz(ms, path: Path) -> Path:
    """The accepted images' active corners, in order: img{k} (N, 2) px, obj{k} (N, 3)."""
    acc = ms.accepted()
    arrays = {"size": np.array(ms.image_size), "n": np.array(len(acc))}
    for k, im in enumerate(acc):
        m = im.active_mask
        arrays[f"img{k}"], arrays[f"obj{k}"] = im.pixels[m], im.points[m]
    np.savez(path, **arrays)
    return path


def omnidir(npz: Path, flags: int, path: str | None) -> dict:
    """cv2.omnidir.calibrate in a child process with ``path`` first on its PYTHONPATH."""
    if path is None:
        return {"unavailable": "no --omnidir-path given"}
    env = {**os.environ, "PYTHONPATH": path}
    out = subprocess.run([sys.executable, "-c", OMNIDIR_SCRIPT, str(npz), str(flags)], env=env,
                         capture_output=True, text=True, cwd=tempfile.gettempdir())
    if out.returncode:
        return {"error": (out.stderr.strip().splitlines() or ["crashed"])[-1]}
    return json.loads(out.stdout)


def raycal(ms, keep=None) -> dict:
    """The unweighted unified fit on the accepted images (``keep``: their indices)."""
    ids = [im.image_id for im in ms.accepted()]
    exclude = () if keep is None else tuple(i for k, i in enumerate(ids) if k not in set(keep))
    cal = calibrate_parametric(ms, "unified", exclude=exclude, weighted=False)
    return {"rms": cal.rms_px(), "n": len(cal.image_ids), "xi": cal.model.xi,
            "skew": getattr(cal.model, "skew", 0.0)}


def fmt(r: dict, key: str, spec: str = ".4f") -> str:
    return format(r[key], spec) if key in r else "n/a"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--omnidir-path", help="folder holding opencv-contrib-python-headless")
    a = ap.parse_args()
    work = Path(tempfile.mkdtemp(prefix="raycal-omnidir-"))
    rows, notes = [], []
    for name in a.sets.split(","):
        ms, n_img = detect(name)
        npz = corners_npz(ms, work / f"{name}.npz")
        om = {k: omnidir(npz, f, a.omnidir_path) for k, f in FLAGS.items()}
        for k, r in om.items():
            if "unavailable" in r:
                notes.append(f"omnidir unavailable ({r['unavailable']}): its columns are n/a; "
                             "install opencv-contrib as the docstring says")
            elif "error" in r:
                notes.append(f"{name}: omnidir {k} failed: {r['error']}")
            elif abs(r["rms_check"] - r["rms"]) > 1e-6 * r["rms"]:
                notes.append(f"{name}: omnidir {k}: returned RMS {r['rms']:.6f} differs from "
                             f"its parameters' {r['rms_check']:.6f}")
        keep = om["default"].get("idx")
        rc_all = raycal(ms)
        rc = rc_all if keep is None or len(keep) == len(ms.accepted()) else raycal(ms, keep)
        rows.append((name, SETS[name], n_img, len(ms.accepted()), om, rc, rc_all))
    print("\n| set | board | boards found / images | omnidir images | omnidir RMS default | "
          "omnidir RMS FIX_SKEW | Raycal unified RMS, same images | ratio | Raycal RMS, every "
          "image | ξ omnidir / Raycal | skew px omnidir / Raycal |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, board, n_img, n_ok, om, rc, rc_all in rows:
        d = om["default"]
        ratio = f"{rc['rms'] / d['rms']:.3f}" if "rms" in d else "n/a"
        print(f"| {name} | {board.split(':')[1]} | {n_ok}/{n_img} | {len(d.get('idx', [])) or 'n/a'} | "
              f"{fmt(d, 'rms')} | {fmt(om['FIX_SKEW'], 'rms')} | {rc['rms']:.4f} | {ratio} | "
              f"{rc_all['rms']:.4f} ({rc_all['n']}) | {fmt(d, 'xi', '.3f')} / {rc['xi']:.3f} | "
              f"{fmt(d, 'skew', '.2f')} / {rc['skew']:.2f} |")
    for line in dict.fromkeys(notes):
        print(f"\n{line}")


if __name__ == "__main__":
    main()
