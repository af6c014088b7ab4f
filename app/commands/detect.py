"""``raycal detect IMAGES... --target SPEC -o S.raycal``: find the target in every image.

Folders expand to the image files they hold (by suffix, sorted); files named
explicitly are always tried. Detection runs on all cores (``--workers``) with a
progress bar on stderr; a per-status summary (and the reason of every image that
failed) goes to stdout. Exit 0 when at least one image gave points, else 2 with
a one-line reason (and no session is written).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from app.cli import UserError
from app.commands.common import refuse_existing


def register(sub) -> None:
    p = sub.add_parser("detect", help="detect the target in images and save a session")
    p.add_argument("images", nargs="+", metavar="IMAGE", help="image files or folders")
    p.add_argument("--target", required=True, metavar="SPEC",
                   help="target spec, e.g. chessboard:9x6:25mm, "
                        "charuco:8x11:30mm:22mm:DICT_5X5_100, circles:4x11:20mm")
    p.add_argument("-o", "--output", required=True, metavar="S.raycal", help="session to write")
    p.add_argument("--force", action="store_true",
                   help="replace an existing session at S.raycal (its calibrations are lost)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="parallel processes (default: all cores)")
    p.add_argument("--mirrored", action="store_true",
                   help="the optics mirror the image (one-mirror catadioptric camera)")
    p.add_argument("--no-fallbacks", action="store_true",
                   help="only the first OpenCV detector (faster, finds fewer boards)")
    p.set_defaults(func=run)


def expand_images(args_images) -> list[Path]:
    """Files as given, folders replaced by their image files; UserError if none."""
    from core.targets import IMAGE_SUFFIXES

    out: list[Path] = []
    for a in args_images:
        p = Path(a)
        if p.is_dir():
            found = sorted(f for f in p.iterdir()
                           if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES)
            if not found:
                raise UserError(f"folder {p} holds no images "
                                f"({', '.join(IMAGE_SUFFIXES[:6])} …)")
            out.extend(found)
        elif p.exists():
            out.append(p)
        else:
            raise UserError(f"no such file or folder: {p}")
    return out


class ProgressBar:
    """A one-line progress bar on a stream (redrawn in place on a terminal)."""

    def __init__(self, stream=None, width: int = 30):
        self.stream = stream or sys.stderr
        self.width = width
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.t0 = time.monotonic()

    def __call__(self, done: int, total: int, message: str) -> None:
        frac = done / total if total else 1.0
        bar = "#" * int(round(frac * self.width))
        rate = done / max(time.monotonic() - self.t0, 1e-9)
        line = (f"[{bar:<{self.width}}] {done}/{total} {rate:.1f} img/s  {message}")
        if self.tty:
            self.stream.write("\r" + line[:110].ljust(110))
            if done >= total:
                self.stream.write("\n")
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def run(args) -> int:
    from core.io.session import Session, SessionError, save_session
    from core.targets import (USABLE, DetectOptions, TargetError, detect_images,
                              parse_target, stop_workers, summary)

    try:
        target = parse_target(args.target)
    except TargetError as e:
        raise UserError(str(e)) from None
    if target.kind == "points":
        raise UserError(f"target {target.spec} cannot be detected in images; "
                        f"use raycal import-matches")
    if args.workers is not None and args.workers < 1:
        raise UserError("--workers must be at least 1")
    refuse_existing(args.output, args.force)
    paths = expand_images(args.images)
    opts = DetectOptions(fallbacks=not args.no_fallbacks, mirrored=args.mirrored)
    t0 = time.monotonic()
    try:
        ms = detect_images([str(p) for p in paths], target, opts, progress=ProgressBar(),
                           workers=args.workers)
    finally:    # the command ends: no wait for a strategy run ahead in vain
        stop_workers()
    dt = time.monotonic() - t0
    counts = summary(ms)
    print(f"{len(ms)} images in {dt:.1f} s: "
          + ", ".join(f"{n} {s}" for s, n in counts.items()))
    for im in ms.images.values():
        if im.detection not in USABLE:
            print(f"  {im.image_id}: {im.detection} ({im.reason})")
    if not any(counts.get(s) for s in USABLE):
        raise UserError(f"the target {target.spec} was found in none of the {len(ms)} images ("
                        + ", ".join(f"{n} {s}" for s, n in counts.items()) + ")")
    try:
        folder = save_session(args.output, Session(matches=ms, settings={
            "target": target.spec, "detect": {"fallbacks": opts.fallbacks,
                                              "mirrored": opts.mirrored}}),
                              overwrite=args.force)
    except SessionError as e:
        raise UserError(str(e)) from None
    print(f"session written to {folder}")
    return 0
