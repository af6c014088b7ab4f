"""Parametric calibration speed against OpenCV on the same corners (issue #20).

Data: simulated 13-image 9×6 pinhole boards at 640×480 (σ 0.3 px) → pinhole;
real corners that ``raycal detect`` finds on ../shared/data → fisheye
(ros_fisheye_mono_8x6) and unified (the catadioptric sets). References on the
same corners: ``cv2.calibrateCamera``, ``cv2.fisheye.calibrate``, and
``cv2.omnidir.calibrate`` — in this interpreter when its OpenCV has the contrib
module, else in ``--omnidir-python`` (an interpreter whose OpenCV has it), else n/a.
Raycal fits unweighted (the objective OpenCV minimises); RMS is the pixel-distance
RMS over the observations each fit used (omnidir may leave images out: its count is
printed). Times: best of ``--repeat`` after a warm-up call, in-process, and as one
command-line process (``raycal calibrate S --no-cv`` against a one-process OpenCV
script; ``raycal calibrate --help`` measured apart as the start cost), idle and
beside one busy process (``python -c "while 1: pass"``). Command lines run with their
bytecode cached (in ``--work``/pycache), as an installed Raycal's is: with
PYTHONDONTWRITEBYTECODE set, every run would compile each Raycal module anew. Their
CPU time (user + system of the process) is printed beside the wall time: on a shared
machine the wall clock measures the load as much as the command.

    python benchmarks/parametric_speed.py [--sets a,b] [--work DIR] [--repeat 3]
        [--omnidir-python PATH] [--no-cli] [--no-busy]
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from core.calib.parametric import calibrate_parametric
from core.io.session import Session, load_session, save_session
from core.matches import ImageMatches, MatchSet
from core.sim import make_camera, planar_grid, random_poses

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
if not DATA.is_dir():                  # a worktree elsewhere
    DATA = Path("/work/shared/data")
SETS = {"sim_pinhole_13": ("pinhole", None), "ros_fisheye_mono_8x6": ("fisheye", "8x6"),
        "ccalib_omnidir_catadioptric": ("unified", "9x6"),
        "ocamcalib_kaidan_catadioptric": ("unified", "11x7"),
        "ocamcalib_mei_catadioptric": ("unified", "8x6")}
OMNI_FLAGS = 2               # cv2.omnidir.CALIB_FIX_SKEW

# one OpenCV calibration of corners.npz: prints {"rms", "times", "n_used"} as JSON
OPENCV_SCRIPT = r"""
import json, sys, time
import cv2, numpy as np
z = np.load(sys.argv[1]); kind = sys.argv[2]; repeat = int(sys.argv[3])
n = (len(z.files) - 1) // 2
objs = [z[f"obj{k}"].reshape(-1, 1, 3) for k in range(n)]
imgs = [z[f"img{k}"].reshape(-1, 1, 2) for k in range(n)]
size = tuple(int(v) for v in z["size"])
def run():
    if kind == "pinhole":
        o32 = [o.astype(np.float32) for o in objs]; i32 = [i.astype(np.float32) for i in imgs]
        _, K, D, rv, tv = cv2.calibrateCamera(o32, i32, size, None, None)
        proj = lambda k: cv2.projectPoints(objs[k], rv[k], tv[k], K, D)[0]
        return range(n), proj
    if kind == "fisheye":
        flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
        crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-10)
        _, K, D, rv, tv = cv2.fisheye.calibrate(objs, imgs, size, None, None, flags=flags,
                                                criteria=crit)
        proj = lambda k: cv2.fisheye.projectPoints(objs[k], rv[k], tv[k], K, D)[0]
        return range(n), proj
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 300, 1e-8)
    _, K, xi, D, rv, tv, idx = cv2.omnidir.calibrate(objs, imgs, size, None, None, None,
                                                     %d, crit)
    idx = np.asarray(idx).ravel()
    at = {int(k): j for j, k in enumerate(idx)}
    proj = lambda k: cv2.omnidir.projectPoints(objs[k], rv[at[k]], tv[at[k]], K,
                                               float(np.ravel(xi)[0]), D)[0]
    return [int(k) for k in idx], proj
used, proj = run()
times = []
for _ in range(repeat):
    t0 = time.perf_counter(); run(); times.append(time.perf_counter() - t0)
e = np.concatenate([np.linalg.norm(proj(k).reshape(-1, 2) - imgs[k].reshape(-1, 2), axis=1)
                    for k in used])
print(json.dumps({"rms": float(np.sqrt(np.mean(e ** 2))), "times": times, "n_used": len(used),
                  "n": n}))
""" % OMNI_FLAGS


def sim_pinhole(noise=0.3, seed=13) -> MatchSet:
    """13 fully visible 9×6 boards seen by a 640×480 pinhole camera, σ ``noise`` px."""
    cam = make_camera("pinhole", seed=1)
    ids, X = planar_grid(9, 6, 0.1)
    R, t = random_poses(cam, X, 13, seed=seed, min_visible=1.0, max_tries=4000)
    rng = np.random.default_rng(seed)
    ms = MatchSet(target="sim", image_size=cam.image_size)
    for k in range(len(R)):
        q = cam.project(X @ R[k].T + t[k]) + noise * rng.standard_normal((len(X), 2))
        ms.add_image(ImageMatches.new(f"g{k:03d}", q, ids, X))
    return ms


def session_for(name: str, work: Path) -> Path:
    """The set's session in ``work`` (detected or simulated once, then reused)."""
    path = work / f"{name}.raycal"
    if path.exists():
        return path
    if SETS[name][1] is None:
        save_session(path, Session(matches=sim_pinhole()))
    else:
        wall([sys.executable, "-m", "app.cli", "detect", str(DATA / name / "images"),
              "--target", f"chessboard:{SETS[name][1]}:1mm", "-o", str(path.resolve())])
    return path


def corners_npz(ms: MatchSet, path: Path) -> Path:
    arrays = {"size": np.array(ms.image_size)}
    for k, im in enumerate(ms.accepted()):
        m = im.active_mask
        arrays[f"img{k}"], arrays[f"obj{k}"] = im.pixels[m], im.points[m]
    np.savez(path, **arrays)
    return path


def opencv_python(kind: str, omni: str | None) -> str | None:
    if kind != "unified" or hasattr(cv2, "omnidir"):
        return sys.executable
    return omni


def best_of(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def wall(cmd, env=None) -> float:
    """Wall time (s) of a command run outside the repository (``-m`` would otherwise
    import the current folder's code, not PYTHONPATH's)."""
    return timed_run(cmd, env)[0]


def timed_run(cmd, env=None) -> tuple[float, float]:
    """(wall, CPU) seconds of a command run as :func:`wall` does."""
    r0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                   cwd=tempfile.gettempdir())
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.perf_counter() - t0, r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime


def best_run(cmd, env, repeat: int) -> tuple[float, float]:
    """(best wall, best CPU) seconds of ``repeat`` runs."""
    runs = [timed_run(cmd, env) for _ in range(repeat)]
    return min(w for w, _ in runs), min(c for _, c in runs)


@contextlib.contextmanager
def busy(on: bool):
    """One other process spinning on a core while the block runs."""
    p = subprocess.Popen([sys.executable, "-c", "while 1: pass"]) if on else None
    try:
        yield
    finally:
        if p is not None:
            p.kill()
            p.wait()


def measure(name, kind, ms, spath, npz, py, a, env) -> dict:
    """Raycal and OpenCV on one set: RMS, in-process best times, CLI best times."""
    row = {"set": name, "model": kind}
    cal = calibrate_parametric(ms, kind, weighted=False)
    row["rc_rms"], row["rc_n"] = cal.rms_px(), len(cal.image_ids)
    row["rc_s"] = best_of(lambda: calibrate_parametric(ms, kind, weighted=False), a.repeat)
    if py:
        out = subprocess.run([py, "-c", OPENCV_SCRIPT, str(npz), kind, str(a.repeat)],
                             check=True, capture_output=True, text=True)
        got = json.loads(out.stdout)
        row.update(cv_rms=got["rms"], cv_s=min(got["times"]), cv_n=got["n_used"])
    if not a.no_cli:
        cli = [sys.executable, "-m", "app.cli", "calibrate", str(spath), "--model", kind, "--no-cv"]
        row["cli_s"], row["cli_cpu"] = best_run(cli, env, a.repeat)
        if py:
            row["cv_cli_s"], row["cv_cli_cpu"] = best_run(
                [py, "-c", OPENCV_SCRIPT, str(npz), kind, "0"], env, a.repeat)
    return row


def fmt(v, spec):
    return "n/a" if v is None else format(v, spec)


def table(rows, title):
    print(f"\n### {title}\n")
    print("| set | model | Raycal RMS px | OpenCV RMS px | images Raycal / OpenCV | Raycal s "
          "| OpenCV s | ratio | CLI Raycal s | CLI OpenCV s | CLI ratio | CLI CPU s Raycal / "
          "OpenCV | CLI CPU ratio |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ratio = r["rc_s"] / r["cv_s"] if "cv_s" in r else None
        cli = r["cli_s"] / r["cv_cli_s"] if "cv_cli_s" in r else None
        cpu = r["cli_cpu"] / r["cv_cli_cpu"] if "cv_cli_cpu" in r else None
        print(f"| {r['set']} | {r['model']} | {r['rc_rms']:.4f} | {fmt(r.get('cv_rms'), '.4f')} | "
              f"{r['rc_n']} / {r.get('cv_n', 'n/a')} | {r['rc_s']:.3f} | {fmt(r.get('cv_s'), '.3f')} | "
              f"{fmt(ratio, '.2f')} | {fmt(r.get('cli_s'), '.2f')} | {fmt(r.get('cv_cli_s'), '.2f')} | "
              f"{fmt(cli, '.2f')} | {fmt(r.get('cli_cpu'), '.3f')} / {fmt(r.get('cv_cli_cpu'), '.3f')} | "
              f"{fmt(cpu, '.2f')} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--work", help="folder keeping the detected sessions between runs")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--omnidir-python", help="interpreter whose OpenCV has cv2.omnidir")
    ap.add_argument("--no-cli", action="store_true")
    ap.add_argument("--no-busy", action="store_true")
    a = ap.parse_args()
    work = Path(a.work or tempfile.mkdtemp(prefix="raycal-paramspeed-")).resolve()
    work.mkdir(parents=True, exist_ok=True)
    env = {"PYTHONPATH": str(Path(__file__).resolve().parents[1]), **os.environ,
           "PYTHONPYCACHEPREFIX": str(work / "pycache")}
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    data = []
    for name in a.sets.split(","):
        kind = SETS[name][0]
        spath = session_for(name, work)
        ms = load_session(spath).matches
        data.append((name, kind, ms, spath, corners_npz(ms, work / f"{name}.npz"),
                     opencv_python(kind, a.omnidir_python)))
    start = best_run([sys.executable, "-m", "app.cli", "calibrate", "--help"], env, a.repeat)
    cv_start = best_run([sys.executable, "-c", "import cv2, numpy"], env, a.repeat)
    print(f"process start: `raycal calibrate --help` {start[0]:.2f} s ({start[1]:.3f} s CPU); "
          f"`python -c 'import cv2, numpy'` {cv_start[0]:.2f} s ({cv_start[1]:.3f} s CPU)")
    for load in ([False] if a.no_busy else [False, True]):
        with busy(load):
            table([measure(*d, a, env) for d in data],
                  "beside one busy process" if load else "idle")


if __name__ == "__main__":
    main()
