"""Step 6 — Export: ray tables (NPZ / CSV, frame, dense), the model (JSON, OpenCV YAML,
COLMAP) and undistorted images of all or selected images, as one background job with
progress and cancel. Each file is written atomically by ``core.io``."""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QAbstractItemView, QCheckBox, QComboBox, QFileDialog, QFormLayout,
                               QGridLayout, QGroupBox, QHBoxLayout, QLabel, QLineEdit,
                               QListWidget, QListWidgetItem, QProgressBar, QPushButton,
                               QRadioButton, QSpinBox, QVBoxLayout)

from app import corelink
from app.images import ImageCache
from app.steps.base import StepPage
from core.jobs import Reporter


def plan_export(opts: dict) -> list[tuple[str, str, str | None]]:
    """The files an export writes, as (kind, file name, image id) triples, in order."""
    out = []
    if opts["rays"]:
        for fmt in opts["ray_formats"]:
            out.append(("rays", f"rays.{fmt}", None))
    for fmt in opts["model_formats"]:
        out.append(("model", {"json": "model.json", "yaml": "model.yaml",
                              "colmap": "cameras.txt"}[fmt], None))
    if opts["undistort"]:
        for iid in opts["images"]:
            out.append(("image", f"undistorted/{Path(iid).stem}.png", iid))
    return out


def run_export(cal, matches, cache_get, opts: dict, progress=None, cancel=None) -> list[str]:
    """Write the planned files into ``opts['folder']``; returns one line per file.

    A file that cannot be made (a YAML of a generic model, say) is reported and
    skipped; the others are still written. Raises Cancelled when cancelled.
    """
    folder = Path(opts["folder"])
    folder.mkdir(parents=True, exist_ok=True)
    plan = plan_export(opts)
    rep = Reporter(progress, cancel, total=len(plan))
    log, table = [], None
    view = None
    for kind, name, iid in plan:
        rep.check()
        path = folder / name
        try:
            if kind == "rays":
                if table is None:
                    table = corelink.ray_table(cal, frame=opts["frame"], dense=opts["dense"],
                                               step=opts.get("step", 1))
                corelink.save_ray_table(path, table)
            elif kind == "model":
                corelink.save_model(path, cal.model)
            else:
                if view is None:
                    corelink.require_central(cal.model)
                    view = corelink.pinhole_view(tuple(opts["size"]), opts["fov"], 0.0, 0.0)
                src = matches[iid]
                img = cache_get(src.path)
                if img is None:
                    raise ValueError(f"cannot read {src.path}")
                path.parent.mkdir(exist_ok=True)
                corelink.write_image(path, corelink.undistort_image(cal.model, img, view))
            log.append(f"wrote {path}")
        except (ValueError, OSError, KeyError, corelink.Unavailable) as e:
            log.append(f"skipped {name}: {str(e).splitlines()[0] if str(e) else type(e).__name__}")
        rep.step(name)
    return log


class ExportPage(StepPage):
    key = "export"
    title = "Export"

    def __init__(self, ctx, cache: ImageCache, parent=None):
        super().__init__(ctx, parent)
        self.cache = cache
        self.job = None
        self.last_log: list[str] = []
        lay = QGridLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        frow = QHBoxLayout()
        frow.addWidget(QLabel("Output folder"))
        self.folder = QLineEdit()
        frow.addWidget(self.folder, 1)
        browse = QPushButton("Browse…")
        frow.addWidget(browse)
        lay.addLayout(frow, 0, 0, 1, 3)

        rays = QGroupBox("Ray table")
        rf = QFormLayout(rays)
        self.rays = QCheckBox("export the calibrated rays")
        self.rays.setChecked(True)
        self.npz, self.csv = QCheckBox("NPZ"), QCheckBox("CSV")
        self.npz.setChecked(True)
        fmts = QHBoxLayout()
        fmts.addWidget(self.npz)
        fmts.addWidget(self.csv)
        self.frame = QComboBox()
        self.dense = QCheckBox("dense: a ray for every pixel (origin_map, direction_map)")
        self.step = QSpinBox()
        self.step.setRange(1, 64)
        self.step.setValue(8)
        self.step.setSuffix(" px")
        self.step.setToolTip("a parametric model's sparse table holds every n-th pixel; "
                             "a generic model's holds its calibrated pixels")
        rf.addRow(self.rays)
        rf.addRow("Formats", fmts)
        rf.addRow("Frame", self.frame)
        rf.addRow("Pixel step", self.step)
        rf.addRow(self.dense)
        lay.addWidget(rays, 1, 0)

        model = QGroupBox("Model")
        ml = QVBoxLayout(model)
        self.json = QCheckBox("Raycal JSON (any model)")
        self.json.setChecked(True)
        self.yaml = QCheckBox("OpenCV YAML (pinhole, fisheye)")
        self.colmap = QCheckBox("COLMAP cameras.txt (pinhole, fisheye)")
        for w in (self.json, self.yaml, self.colmap):
            ml.addWidget(w)
        self.model_note = QLabel()
        self.model_note.setObjectName("hint")
        self.model_note.setWordWrap(True)
        ml.addWidget(self.model_note)
        ml.addStretch(1)
        lay.addWidget(model, 1, 1)

        und = QGroupBox("Undistorted images")
        ul = QFormLayout(und)
        self.undistort = QCheckBox("export perspective (undistorted) images")
        self.undistort.setChecked(True)
        self.all_images = QRadioButton("all images")
        self.sel_images = QRadioButton("selected images")
        self.all_images.setChecked(True)
        which = QHBoxLayout()
        which.addWidget(self.all_images)
        which.addWidget(self.sel_images)
        self.fov = QSpinBox()
        self.fov.setRange(10, 170)
        self.fov.setValue(100)
        self.fov.setSuffix("°")
        self.width_, self.height_ = QSpinBox(), QSpinBox()
        for sb, v in ((self.width_, 800), (self.height_, 600)):
            sb.setRange(16, 8192)
            sb.setValue(v)
        size = QHBoxLayout()
        size.addWidget(self.width_)
        size.addWidget(QLabel("×"))
        size.addWidget(self.height_)
        self.images = QListWidget()
        self.images.setSelectionMode(QAbstractItemView.SelectionMode.ExtendedSelection)
        ul.addRow(self.undistort)
        ul.addRow("Images", which)
        ul.addRow("Field of view", self.fov)
        ul.addRow("Size", size)
        ul.addRow(self.images)
        lay.addWidget(und, 1, 2)

        brow = QHBoxLayout()
        self.export_btn = QPushButton("Export")
        self.export_btn.setObjectName("primary")
        self.cancel_btn = QPushButton("Cancel")
        self.cancel_btn.setEnabled(False)
        self.progress = QProgressBar()
        brow.addWidget(self.export_btn)
        brow.addWidget(self.cancel_btn)
        brow.addWidget(self.progress, 1)
        lay.addLayout(brow, 2, 0, 1, 3)
        self.log = QListWidget()
        lay.addWidget(self.log, 3, 0, 1, 3)
        lay.setRowStretch(3, 1)

        browse.clicked.connect(self._browse)
        self.export_btn.clicked.connect(self.export)
        self.cancel_btn.clicked.connect(lambda: self.job and self.job.cancel())
        ctx.state.reset.connect(self.refresh)
        ctx.state.calibrations_changed.connect(self.refresh)
        ctx.state.chosen_changed.connect(lambda _n: self.refresh())
        ctx.state.path_changed.connect(lambda _p: self._default_folder())
        self.refresh()

    def _browse(self) -> None:
        d = QFileDialog.getExistingDirectory(self, "Export into folder", self.folder.text())
        if d:
            self.folder.setText(d)

    def _default_folder(self) -> None:
        if not self.folder.text() or self.folder.property("auto"):
            p = self.ctx.state.path
            base = Path(p).parent / f"{Path(p).stem}-export" if p else Path.home() / "raycal-export"
            self.folder.setText(str(base))
            self.folder.setProperty("auto", True)

    def refresh(self) -> None:
        name, cal = self.ctx.state.chosen_calibration()
        if cal is None:
            self.show_empty("Nothing to export yet: calibrate first (Pose chaining or Model "
                            "comparison) and choose the model to keep.",
                            "Go to Model comparison", lambda: self.ctx.go_to("comparison"))
            return
        self.show_content()
        self._default_folder()
        keep = self.frame.currentData()
        self.frame.clear()
        self.frame.addItem(f"{cal.frame} (the calibration's own frame)", cal.frame)
        if cal.kind == "central" and cal.frame != "camera":
            self.frame.addItem("camera (centre at the origin, z forward)", "camera")
        for k, iid in enumerate(cal.image_ids[:40]):
            if f"grid:{k}" != cal.frame:
                self.frame.addItem(f"grid:{k} ({iid})", f"grid:{k}")
        i = self.frame.findData(keep)
        self.frame.setCurrentIndex(max(i, 0))
        simple = getattr(cal.model, "name", "") in ("pinhole", "fisheye")
        self.model_note.setText(f"Exporting the <b>{name}</b> model."
                                + ("" if simple else " YAML and COLMAP hold only pinhole and fisheye "
                                   "models; for this one they will be skipped."))
        central = cal.kind == "central"
        self.undistort.setEnabled(central)
        if not central:
            self.undistort.setChecked(False)
            self.undistort.setToolTip("a non-central model has no single viewpoint to undistort to")
        keep_sel = {it.data(Qt.ItemDataRole.UserRole) for it in self.images.selectedItems()}
        self.images.clear()
        for im in self.ctx.state.matches.images.values():
            if im.path:
                it = QListWidgetItem(im.image_id)
                it.setData(Qt.ItemDataRole.UserRole, im.image_id)
                self.images.addItem(it)
                it.setSelected(im.image_id in keep_sel)

    def options(self) -> dict:
        if self.all_images.isChecked():
            ids = [self.images.item(i).data(Qt.ItemDataRole.UserRole) for i in range(self.images.count())]
        else:
            ids = [it.data(Qt.ItemDataRole.UserRole) for it in self.images.selectedItems()]
        return {
            "folder": self.folder.text(), "rays": self.rays.isChecked(),
            "ray_formats": [f for f, w in (("npz", self.npz), ("csv", self.csv)) if w.isChecked()],
            "frame": self.frame.currentData(), "dense": self.dense.isChecked(),
            "step": self.step.value(),
            "model_formats": [f for f, w in (("json", self.json), ("yaml", self.yaml),
                                             ("colmap", self.colmap)) if w.isChecked()],
            "undistort": self.undistort.isChecked() and self.undistort.isEnabled(),
            "images": ids, "fov": float(self.fov.value()),
            "size": [self.width_.value(), self.height_.value()],
        }

    def export(self):
        if self.job is not None:
            return None
        name, cal = self.ctx.state.chosen_calibration()
        opts = self.options()
        if cal is None:
            return None
        if not opts["folder"]:
            self.ctx.error("choose an output folder first")
            return None
        if not plan_export(opts):
            self.ctx.error("nothing selected to export")
            return None
        ms, get = self.ctx.state.matches, self.cache.get
        self.ctx.state.set_setting("export", {k: v for k, v in opts.items() if k != "images"}, dirty=False)
        self.export_btn.setEnabled(False)
        self.cancel_btn.setEnabled(True)
        self.log.clear()

        def end():
            self.job = None
            self.export_btn.setEnabled(True)
            self.cancel_btn.setEnabled(False)

        def done(log):
            end()
            self.last_log = log
            self.log.addItems(log)
            n = sum(1 for line in log if line.startswith("wrote"))
            self.ctx.info(f"exported {n} files to {opts['folder']}")

        def progress(d, total, message):
            self.progress.setRange(0, max(total, 1))
            self.progress.setValue(d)
            self.progress.setFormat(f"%v / %m  {message}")

        self.job = self.ctx.runner.start(
            f"Exporting {name}", lambda p, c: run_export(cal, ms, get, opts, p, c),
            on_done=done, on_error=lambda m: (end(), self.ctx.error(f"export failed: {m}")),
            on_cancel=lambda: (end(), self.log.addItem("export cancelled"), self.ctx.info("export cancelled")),
            on_progress=progress)
        return self.job

    def badge(self) -> str:
        return f"{len([x for x in self.last_log if x.startswith('wrote')])} files" if self.last_log else ""

    def gui_state(self) -> dict:
        return {"folder": self.folder.text() if not self.folder.property("auto") else ""}

    def restore_gui_state(self, d: dict) -> None:
        if d.get("folder"):
            self.folder.setText(d["folder"])
            self.folder.setProperty("auto", False)
