"""The bundled demo: small image sets under ``resources/demo/`` that ``raycal`` opens.

``resources/demo/demo.json`` lists the sets (folder, target spec, description); the
README beside it gives each set's provenance and licence. :func:`open_demo` loads a
set into the session state as a new, unsaved session with its images and target
chosen, ready for detection.

The real sets were made from the BSD-licensed shared data with::

    python -m app.demo build --data /work/shared/data

which copies a subset of each set, downscaled where large, and renders the
simulated sets with ``core.sim`` when it is part of the build.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import resources

DEMO_DIR = resources.path("demo")
DEFAULT_SET = "ros_fisheye"

# (key, source folder in the shared data, images to take, scale, target spec, title, camera)
REAL_SETS = (
    ("ros_fisheye", "ros_fisheye_mono_8x6",
     ["left-%04d.png" % i for i in (0, 2, 4, 6, 9, 11, 13, 15, 17, 19)], 1.0,
     "chessboard:8x6:25mm", "Fisheye camera (real, ROS image_pipeline)", "fisheye"),
    ("omnidir_catadioptric", "ccalib_omnidir_catadioptric",
     ["%d.jpg" % i for i in range(1, 11)], 0.5,
     "chessboard:9x6:25mm", "Catadioptric camera (real, OpenCV omnidir data)", "catadioptric"),
)


def demo_sets() -> list[dict]:
    """The demo sets listed in ``resources/demo/demo.json`` whose folder exists."""
    f = DEMO_DIR / "demo.json"
    try:
        sets = json.loads(f.read_text("utf-8"))["sets"]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError):
        return []
    return [s for s in sets if (DEMO_DIR / s["folder"]).is_dir()]


def demo_set(key: str | None = None) -> dict:
    sets = demo_sets()
    if not sets:
        raise FileNotFoundError(f"the demo is missing from {DEMO_DIR}")
    key = key or DEFAULT_SET
    for s in sets:
        if s["key"] == key:
            return s
    raise KeyError(f"no demo set {key!r}; there are: {', '.join(s['key'] for s in sets)}")


def demo_images(s: dict) -> list[str]:
    from app.images import image_files

    return image_files(DEMO_DIR / s["folder"])


def open_demo(state, key: str | None = None) -> dict:
    """Load demo set ``key`` into ``state`` as a new session (images + target); returns the set."""
    s = demo_set(key)
    state.new(title=f"demo — {s['title']}")
    state.settings["target"] = s["target"]
    state.settings["demo"] = s["key"]
    state.settings["detect_options"] = dict(s.get("detect_options", {}))
    state.image_paths = demo_images(s)
    state.matches.target = s["target"]
    state.reset.emit()
    return s


# --- building the demo from the shared data ----------------------------------------------------
def _build_real(data: Path, out: Path) -> list[dict]:
    import cv2

    sets = []
    for key, src, names, scale, target, title, camera in REAL_SETS:
        folder = out / key
        folder.mkdir(parents=True, exist_ok=True)
        for name in names:
            img = cv2.imread(str(data / src / "images" / name), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise FileNotFoundError(f"cannot read {data / src / 'images' / name}")
            if scale != 1.0:
                img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            cv2.imwrite(str(folder / (Path(name).stem + ".jpg")), img, [cv2.IMWRITE_JPEG_QUALITY, 90])
        sets.append({"key": key, "folder": key, "target": target, "title": title,
                     "camera": camera, "source": src, "kind": "real"})
    return sets


def _build_simulated(out: Path) -> list[dict]:
    """Render simulator images of a fisheye, a catadioptric and a multi-camera rig."""
    import cv2

    from core.sim import make_camera, random_poses
    from core.sim.render import render_board
    from core.targets import parse_target

    spec = "chessboard:9x6:30mm"
    board = parse_target(spec)
    sets = []
    for key, camera, title in (("sim_fisheye", "fisheye", "Fisheye camera, 200° (simulated)"),
                               ("sim_catadioptric", "parabolic", "Para-catadioptric camera (simulated)"),
                               ("sim_multicam", "rig", "Three-camera rig as one camera (simulated)")):
        cam = make_camera(camera, image_size=(640, 480), seed=3)
        R, t = random_poses(cam, board.points, 10, seed=7)
        folder = out / key
        folder.mkdir(parents=True, exist_ok=True)
        for k in range(len(R)):
            img, _corners, _ids = render_board(cam, R[k], t[k], board, blur_sigma=0.6,
                                               noise_sigma=2.0, seed=k)
            cv2.imwrite(str(folder / f"{key}-{k:02d}.png"), img)
        sets.append({"key": key, "folder": key, "target": spec, "title": title,
                     "camera": camera, "kind": "simulated"})
    return sets


def build(data: Path, out: Path = DEMO_DIR) -> list[dict]:
    out.mkdir(parents=True, exist_ok=True)
    sets = _build_real(data, out)
    try:
        sets += _build_simulated(out)
    except ImportError as e:
        print(f"simulated sets skipped: {e}", file=sys.stderr)
    from core.io.atomic import atomic_write_text

    atomic_write_text(out / "demo.json", json.dumps({"default": DEFAULT_SET, "sets": sets}, indent=1))
    return sets


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m app.demo", description="build the bundled demo")
    ap.add_argument("command", choices=["build"])
    ap.add_argument("--data", default="/work/shared/data", help="the shared data folder")
    args = ap.parse_args(argv)
    for s in build(Path(args.data)):
        print(f"{s['key']}: {len(demo_images(s))} images, {s['target']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
