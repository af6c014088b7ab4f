"""``raycal undistort S IMAGES... --fov 90 --size 1280x720 [--orientation yaw,pitch,roll] -o DIR``

Perspective views (undistorted images) of a batch of images taken by the session's
calibrated camera, computed in parallel with a progress bar. Each output keeps its
input's file format, bit depth (8 or 16 bit) and channels, and its file name.
Axial and non-central cameras have no single viewpoint: their views need a scene
depth (``--depth``) and are exact only for scene points at that depth.
"""
from __future__ import annotations

import os
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from app.cli import UserError
from app.commands.common import ProgressBar, open_session, parse_size
from app.commands.export import pick_calibration


def register(sub) -> None:
    p = sub.add_parser("undistort", help="perspective views / undistorted images of a batch")
    p.add_argument("session", help="a NAME.raycal session")
    p.add_argument("images", nargs="+", help="images taken by the calibrated camera")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--fov", type=float, help="horizontal field of view, degrees (default 90)")
    g.add_argument("--focal", type=float, help="focal length of the view, output pixels")
    p.add_argument("--size", default="1280x720", help="output WIDTHxHEIGHT (default 1280x720)")
    p.add_argument("--orientation", default="0,0,0", metavar="YAW,PITCH,ROLL",
                   help="view direction in degrees: yaw right, pitch up, roll (default 0,0,0; "
                        "write --orientation=-30,0,0 when the first angle is negative)")
    p.add_argument("--look-at", metavar="U,V",
                   help="centre the view on this source pixel (instead of yaw and pitch)")
    p.add_argument("--interpolation", default="bilinear",
                   choices=("nearest", "bilinear", "bicubic", "lanczos"))
    p.add_argument("--depth", type=float,
                   help="scene depth (target units) for axial / non-central cameras")
    p.add_argument("--surface", default="plane", choices=("plane", "sphere"),
                   help="scene surface at --depth (default: plane facing the view)")
    p.add_argument("--calibration", metavar="NAME", help="which calibration of the session")
    p.add_argument("--save-map", action="store_true",
                   help="also write the remap table and view intrinsics to DIR/undistort_map.npz")
    p.add_argument("--jobs", type=int, default=0, help="worker threads (default: all cores)")
    p.set_defaults(func=run)


def _numbers(text: str, n: int, what: str) -> list[float]:
    """``n`` finite comma-separated numbers; UserError otherwise."""
    import math

    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise UserError(f"{what} must be {n} comma-separated finite numbers, got {text!r}")
    return vals


def _finite_options(args) -> None:
    """--fov, --focal and --depth, when given, are finite numbers."""
    import math

    for name in ("fov", "focal", "depth"):
        v = getattr(args, name)
        if v is not None and not math.isfinite(v):
            raise UserError(f"--{name} must be a finite number, got {v}")


def build_table(model, args):
    """The remap table and the view for the command's options."""
    from core.synth import PinholeView, SynthError, perspective_map
    from core.synth.noncentral import EXACTNESS_NOTE, depth_view_map

    yaw, pitch, roll = _numbers(args.orientation, 3, "--orientation")
    look = _numbers(args.look_at, 2, "--look-at") if args.look_at else None
    fov = args.fov if args.fov is not None or args.focal is not None else 90.0
    try:
        view = PinholeView.make(parse_size(args.size), fov=fov, focal=args.focal, yaw=yaw,
                                pitch=pitch, roll=roll, look_at=look, model=model)
        if model.kind == "central":
            return perspective_map(model, view), view
        if args.depth is None:
            raise UserError(f"the model is {model.kind}: a perspective view is exact only at "
                            "one scene depth; give --depth D (target units) "
                            "[--surface plane|sphere]")
        print("note: " + EXACTNESS_NOTE.format(kind=model.kind, surface=args.surface,
                                               depth=args.depth), file=sys.stderr)
        return depth_view_map(model, view, args.depth, args.surface), view
    except SynthError as e:
        raise UserError(str(e)) from None


def run(args) -> int:
    import numpy as np

    from core.io.atomic import WriteError, atomic_save_npz

    _finite_options(args)
    parse_size(args.size)                          # before any work: a bad or huge size
    _numbers(args.orientation, 3, "--orientation")
    if args.look_at:
        _numbers(args.look_at, 2, "--look-at")
    session = open_session(args.session)
    _, cal = pick_calibration(session, args.calibration, args.session)
    model = cal.model
    inputs = [Path(p) for p in args.images]
    names = {}
    for p in inputs:
        if p.name in names:
            raise UserError(f"two input images are both named {p.name} ({names[p.name]}, {p}); "
                            "their outputs would collide")
        names[p.name] = p
    out_dir = Path(args.output)
    if out_dir.exists() and not out_dir.is_dir():
        raise UserError(f"output {out_dir} exists and is not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"cannot create output folder {out_dir}: {e.strerror or e}") from None
    for p in inputs:
        if p.resolve().parent == out_dir.resolve():
            raise UserError(f"output folder {out_dir} holds the input {p.name}; choose another")
    table, view = build_table(model, args)
    if args.save_map:
        try:
            atomic_save_npz(out_dir / "undistort_map.npz", map_x=table.map_x, map_y=table.map_y,
                            valid=table.valid, K=view.K, R=view.rotation,
                            size=np.array(view.size), source_size=np.array(model.image_size))
        except WriteError as e:
            raise UserError(str(e)) from None
    bar = ProgressBar("undistort")
    done, failures = 0, []
    jobs = args.jobs if args.jobs and args.jobs > 0 else (os.cpu_count() or 1)
    with ThreadPoolExecutor(max_workers=min(jobs, len(inputs))) as pool:
        futures = [pool.submit(undistort_file, table, model.image_size, p, out_dir / p.name,
                               args.interpolation) for p in inputs]
        for p, f in zip(inputs, futures):
            err = f.result()
            done += 1
            if err:
                failures.append(f"{p}: {err}")
            bar(done, len(inputs), p.name)
    print(f"wrote {len(inputs) - len(failures)} of {len(inputs)} views to {out_dir} "
          f"({view.size[0]}x{view.size[1]}, fov {view.fov[0]:.1f}°)")
    if failures:
        for line in failures:
            print(f"failed: {line}", file=sys.stderr)
        raise UserError(f"{len(failures)} of {len(inputs)} images failed; first: {failures[0]}")
    return 0


def undistort_file(table, source_size, src: Path, dst: Path, interpolation: str) -> str | None:
    """Remap one image file into ``dst`` (same format); the reason on failure, else None."""
    import cv2
    import numpy as np

    from core.io.atomic import WriteError, atomic_write_bytes

    try:
        data = np.fromfile(src, dtype=np.uint8)
    except OSError as e:
        return f"cannot read: {e.strerror or e}"
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
    if img is None:
        return "not a readable image"
    h, w = img.shape[:2]
    if (w, h) != tuple(source_size):
        return (f"image is {w}x{h} but the camera was calibrated at "
                f"{source_size[0]}x{source_size[1]}")
    out = table.apply(img, interpolation)
    try:
        ok, buf = cv2.imencode(src.suffix or ".png", out)
    except cv2.error:
        ok = False
    if not ok:
        return f"cannot encode a {out.dtype} image as {src.suffix or 'png'}"
    try:
        atomic_write_bytes(dst, buf.tobytes())
    except WriteError as e:
        return str(e)
    return None
