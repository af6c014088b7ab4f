"""Export, the state and the calls: plan the files of an export, write them in the
background (ray tables, the model, undistorted images), keep the log.

    p = ExportPresenter(ctx, cache.get)
    p.export({"folder": "out", "rays": True, "ray_formats": ["npz"], "frame": "grid:0",
              "dense": False, "step": 8, "model_formats": ["json"], "undistort": False,
              "images": [], "fov": 100.0, "size": [800, 600],
              "yaw": 0.0, "pitch": 0.0, "roll": 0.0,    # degrees; 0: the camera's own view
              "shade": True})    # hatch the part of a view the model does not image
    p.last_log                     # one line per file once the job has finished

Each file is written atomically by ``core.io``; a file that cannot be made is
reported in the log and skipped.
"""
from __future__ import annotations

from pathlib import Path

import cv2
from PySide6.QtCore import QObject

from app.job_control import JobControl
from core.io.atomic import WriteError, atomic_write_bytes
from core.io.model_io import ModelFileError, save_model
from core.io.raytable import RayTableError, ray_table, save_ray_table
from core.jobs import Reporter
from core.models import ModelError
from core.synth import PinholeView, SynthError, mark_unimaged, perspective_map
from core.synth.perspective import require_central

MODEL_FILES = {"json": "model.json", "yaml": "model.yaml", "colmap": "cameras.txt"}


def plan_export(opts: dict) -> list[tuple[str, str, str | None]]:
    """The files an export writes, as (kind, file name, image id) triples, in order."""
    out = []
    if opts["rays"]:
        for fmt in opts["ray_formats"]:
            out.append(("rays", f"rays.{fmt}", None))
    for fmt in opts["model_formats"]:
        out.append(("model", MODEL_FILES[fmt], None))
    if opts["undistort"]:
        for iid in opts["images"]:
            out.append(("image", f"undistorted/{Path(iid).stem}.png", iid))
    return out


def write_image(path: Path, image_rgb) -> None:
    """Encode an RGB (or grey) image by the file's extension and write it atomically."""
    img = image_rgb if image_rgb.ndim == 2 else cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(path.suffix or ".png", img)
    if not ok:
        raise WriteError(f"cannot encode {path}")
    atomic_write_bytes(path, buf.tobytes())


def export_view(opts: dict) -> PinholeView:
    """The virtual pinhole camera of the undistorted images of ``opts``."""
    return PinholeView.make(tuple(opts["size"]), fov=opts["fov"], yaw=float(opts.get("yaw", 0.0)),
                            pitch=float(opts.get("pitch", 0.0)), roll=float(opts.get("roll", 0.0)))


def write_undistorted(path: Path, remap, image, source: str | None, shade: bool) -> str:
    """Write ``image`` seen through ``remap``, the part the model does not image hatched
    when ``shade``; returns the log's note on the imaged fraction."""
    if image is None:
        raise FileNotFoundError(f"cannot read {source}")
    path.parent.mkdir(exist_ok=True)
    out = remap.apply(image)
    write_image(path, mark_unimaged(out, remap.valid) if shade else out)
    return (f" ({remap.valid.mean():.0%} of the view imaged"
            + ("; the rest hatched)" if shade else ")"))


def run_export(cal, matches, cache_get, opts: dict, progress=None, cancel=None) -> list[str]:
    """Write the planned files into ``opts['folder']``; returns one line per file.

    A file that cannot be made (a YAML of a generic model, say) is reported and
    skipped; the others are still written. Raises Cancelled when cancelled.
    """
    folder = Path(opts["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    plan = plan_export(opts)
    rep = Reporter(progress, cancel, total=len(plan))
    log, table, remap = [], None, None
    for kind, name, iid in plan:
        rep.check()
        path, note = folder / name, ""
        try:
            if kind == "rays":
                if table is None:
                    table = ray_table(cal, frame=opts["frame"], dense=opts["dense"],
                                      step=opts.get("step", 1))
                save_ray_table(path, table)
            elif kind == "model":
                save_model(path, cal.model)
            else:
                if remap is None:
                    require_central(cal.model)
                    remap = perspective_map(cal.model, export_view(opts))
                note = write_undistorted(path, remap, cache_get(matches[iid].path),
                                         matches[iid].path, opts.get("shade", True))
            log.append(f"wrote {path}{note}")
        except (RayTableError, ModelFileError, ModelError, SynthError, OSError, KeyError) as e:
            log.append(f"skipped {name}: {str(e).splitlines()[0] if str(e) else type(e).__name__}")
        rep.step(name)
    return log


def default_folder(session_path: str | None) -> Path:
    """Where an export goes by default: ``NAME-export`` beside the session, else
    ``~/raycal-export``."""
    if session_path:
        return Path(session_path).parent / f"{Path(session_path).stem}-export"
    return Path.home() / "raycal-export"


def frame_choices(cal) -> list[tuple[str, str]]:
    """(label, frame) of every frame a ray table of ``cal`` can be written in."""
    out = [(f"{cal.frame} (the calibration's own frame)", cal.frame)]
    if cal.kind == "central" and cal.frame != "camera":
        out.append(("camera (centre at the origin, z forward)", "camera"))
    for k, iid in enumerate(cal.image_ids[:40]):
        if f"grid:{k}" != cal.frame:
            out.append((f"grid:{k} ({iid})", f"grid:{k}"))
    return out


class ExportPresenter(QObject):
    """The chosen calibration's export; the run's signals are those of ``control``
    (``finished(log lines)``, ``failed(message)``, ``cancelled`` …)."""

    def __init__(self, ctx, cache_get, parent=None):
        super().__init__(parent)
        self.ctx, self.cache_get = ctx, cache_get
        self.control = JobControl(ctx.runner, self)
        self.last_log: list[str] = []
        self._folder = ""
        self.control.finished.connect(self._exported)
        self.control.failed.connect(lambda m: self.ctx.error(f"export failed: {m}"))
        self.control.cancelled.connect(lambda: self.ctx.info("export cancelled"))

    def chosen(self):
        """(name, Calibration) of the model to export, (None, None) before any."""
        return self.ctx.state.chosen_calibration()

    def model_note(self) -> str:
        name, cal = self.chosen()
        simple = getattr(cal.model, "name", "") in ("pinhole", "fisheye")
        return (f"Exporting the <b>{name}</b> model."
                + ("" if simple else " YAML and COLMAP hold only pinhole and fisheye "
                   "models; for this one they will be skipped."))

    def view_angles(self) -> dict | None:
        """The Perspective views step's current orientation (degrees: fov, yaw, pitch,
        roll), or None before it showed a view."""
        a = self.ctx.state.settings.get("perspective")
        if not isinstance(a, dict) or not all(k in a for k in ("fov", "yaw", "pitch", "roll")):
            return None
        return {k: float(a[k]) for k in ("fov", "yaw", "pitch", "roll")}

    def image_ids(self) -> list[str]:
        """Ids of the images with a file (those that can be undistorted)."""
        return [im.image_id for im in self.ctx.state.matches.images.values() if im.path]

    def export(self, opts: dict):
        """Write the files of ``opts`` in the background; None when refused."""
        if self.control.busy():
            return None
        name, cal = self.chosen()
        if cal is None:
            return None
        if not opts["folder"]:
            self.ctx.error("choose an output folder first")
            return None
        if not plan_export(opts):
            self.ctx.error("nothing selected to export")
            return None
        ms, get = self.ctx.state.matches, self.cache_get
        self.ctx.state.set_setting("export", {k: v for k, v in opts.items() if k != "images"},
                                   dirty=False)
        self._folder = opts["folder"]
        return self.control.start(f"Exporting {name}",
                                  lambda p, c: run_export(cal, ms, get, opts, p, c))

    def _exported(self, log: list[str]) -> None:
        self.last_log = log
        n = sum(1 for line in log if line.startswith("wrote"))
        self.ctx.info(f"exported {n} files to {self._folder}")

    def badge(self) -> str:
        n = len([x for x in self.last_log if x.startswith("wrote")])
        return f"{n} files" if self.last_log else ""
