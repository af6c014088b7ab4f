"""Images & target, the state and the calls: the session's image files, the target
spec (checked by ``core.targets.parse_target``) and the background detection of
``core.targets.detect_images``.

    p = ImagesPresenter(ctx)
    p.add_paths(["calib/"])                 # files and the images of folders
    p.set_target("chessboard:9x6:25mm")     # "" when the core accepts it, else its reason
    p.detect({"fallbacks": True, "rectify": True, "mirrored": False})
"""
from __future__ import annotations

import re
from pathlib import Path

from PySide6.QtCore import QObject

from app.images import IMAGE_SUFFIXES, image_files
from app.job_control import JobControl
from core.targets import (DetectOptions, TargetError, detect_images, parse_target,
                          start_workers)

_SPEC = re.compile(r"^(\w+):(\d+)x(\d+):([\d.]+)([a-z]*)(?::([\d.]+)([a-z]*))?(?::(\w+))?")


def spec_string(kind: str, cols: int, rows: int, size: float, unit: str,
                marker: float = 0.0, dictionary: str = "") -> str:
    """The core target spec of the chooser's fields (``chessboard:9x6:25mm`` …)."""
    s = f"{size:g}{unit}"
    if kind == "charuco":
        return f"charuco:{cols}x{rows}:{s}:{marker:g}{unit}:{dictionary}"
    return f"{kind}:{cols}x{rows}:{s}"


def spec_fields(spec: str) -> dict | None:
    """The chooser's fields of a spec string (kind, cols, rows, size, unit, marker,
    dictionary; marker and dictionary None when absent); None when it does not parse."""
    m = _SPEC.match(spec or "")
    if not m:
        return None
    kind, c, r, s, u, mk, _u2, d = m.groups()
    return {"kind": kind, "cols": int(c), "rows": int(r), "size": float(s), "unit": u or "",
            "marker": float(mk) if mk else None, "dictionary": d}


def detection_summary(ms) -> str:
    """One line on the last detection: how many images per detection status, the target."""
    if not ms.images:
        return "Not detected yet."
    counts: dict[str, int] = {}
    for im in ms.images.values():
        counts[im.detection] = counts.get(im.detection, 0) + 1
    return ("Last detection: " + ", ".join(f"{n} {k}" for k, n in counts.items())
            + f" — target {ms.target}")


class ImagesPresenter(QObject):
    """The run's signals are those of ``control`` (``finished(MatchSet)`` …)."""

    def __init__(self, ctx, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        self.control = JobControl(ctx.runner, self)
        self.control.finished.connect(self._detected)
        self.control.failed.connect(lambda m: self.ctx.error(f"detection failed: {m}"))
        self.control.cancelled.connect(lambda: self.ctx.info("detection cancelled"))

    def target_spec(self) -> str:
        """The spec of the session (its setting, else its match set's target), or ""."""
        st = self.ctx.state
        return st.settings.get("target") or st.matches.target or ""

    def set_target(self, spec: str) -> str:
        """Keep ``spec`` as the session's target; "" when the core accepts it, else why not."""
        try:
            parse_target(spec)
            why = ""
        except TargetError as e:
            why = str(e)
        self.ctx.state.set_setting("target", spec, dirty=bool(self.ctx.state.image_paths))
        return why

    def detect_settings(self) -> dict:
        return self.ctx.state.settings.get("detect_options", {})

    # --- images ----------------------------------------------------------------------------
    def add_paths(self, paths) -> int:
        """Add image files and the images of folders; returns how many were added."""
        found: list[str] = []
        for p in paths:
            p = Path(p)
            if p.is_dir():
                found += image_files(p)
            elif p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES:
                found.append(str(p))
        new = [p for p in found if p not in self.ctx.state.image_paths]
        if not new and found:
            self.ctx.info("those images are already in the session")
            return 0
        if not found:
            self.ctx.error("no image files there (PNG, JPEG, BMP, TIFF, PGM …)")
            return 0
        self.ctx.state.set_images(self.ctx.state.image_paths + new)
        start_workers()     # detection is next: its worker processes start meanwhile
        self.ctx.info(f"added {len(new)} images")
        return len(new)

    def remove_paths(self, gone: set[str]) -> None:
        if gone:
            self.ctx.state.set_images([p for p in self.ctx.state.image_paths if p not in gone])

    # --- detection ---------------------------------------------------------------------------
    def detect(self, spec: str, options: dict):
        """Detect ``spec`` in every image in the background; None when refused."""
        st = self.ctx.state
        if not st.image_paths:
            self.ctx.error("open some images first")
            return None
        if self.control.busy():
            return None
        try:
            target = parse_target(spec)
        except TargetError as e:
            self.ctx.error(str(e))
            return None
        opts = DetectOptions(**options)
        paths = list(st.image_paths)
        st.set_setting("detect_options", dict(options))

        def work(progress, cancel):
            return detect_images(paths, target, opts, progress=progress, cancel=cancel)

        job = self.control.start(f"Detecting {spec}", work)
        self.control.progress.emit(0, len(paths), f"Detecting {spec} in {len(paths)} images…")
        return job

    def _detected(self, ms) -> None:
        self.ctx.state.set_matches(ms)
        ok = sum(1 for im in ms.images.values() if im.detection in ("ok", "partial"))
        self.ctx.info(f"target found in {ok} of {len(ms)} images")

    def cancel(self) -> None:
        self.control.cancel()

    def badge(self) -> str:
        st = self.ctx.state
        return f"{len(st.image_paths)} images" if st.image_paths else "no images"
