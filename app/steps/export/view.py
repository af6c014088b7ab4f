"""Step 6 — Export: ray tables (NPZ / CSV, frame, dense), the model (JSON, OpenCV YAML,
COLMAP) and undistorted images of all or selected images, as one background job with
progress and cancel. The files are planned and written by the :class:`ExportPresenter`;
this page holds the choices and shows the log."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QAbstractItemView, QCheckBox, QComboBox, QFileDialog, QFormLayout,
                               QGridLayout, QGroupBox, QLabel, QLineEdit, QListWidget,
                               QListWidgetItem, QPushButton, QRadioButton, QSpinBox,
                               QVBoxLayout)

from app.images import ImageCache
from app.steps.base import StepPage, row
from app.steps.export.presenter import ExportPresenter, default_folder, frame_choices
from widgets.run_control import RunControl


class ExportPage(StepPage):
    key = "export"
    title = "Export"
    refresh_on_show = True  # the Perspective views' orientation may have changed

    def __init__(self, ctx, cache: ImageCache, parent=None):
        super().__init__(ctx, parent)
        self.cache = cache
        self.presenter = p = ExportPresenter(ctx, cache.get, self)
        lay = QGridLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        self.folder = QLineEdit()
        browse = QPushButton("Browse…")
        lay.addLayout(row(QLabel("Output folder"), (self.folder, 1), browse), 0, 0, 1, 3)
        lay.addWidget(self._build_rays(), 1, 0)
        lay.addWidget(self._build_model(), 1, 1)
        lay.addWidget(self._build_images(), 1, 2)
        self.run_control = RunControl("Export", fmt="%v / %m  {message}")
        lay.addWidget(self.run_control, 2, 0, 1, 3)
        self.log = QListWidget()
        lay.addWidget(self.log, 3, 0, 1, 3)
        lay.setRowStretch(3, 1)

        browse.clicked.connect(self._browse)
        self.run_control.run_clicked.connect(self.export)
        self.run_control.bind(p.control)
        p.control.finished.connect(self.log.addItems)
        p.control.cancelled.connect(lambda: self.log.addItem("export cancelled"))
        ctx.state.reset.connect(self.refresh)
        ctx.state.calibrations_changed.connect(self.refresh)
        ctx.state.chosen_changed.connect(lambda _n: self.refresh())
        ctx.state.path_changed.connect(lambda _p: self._default_folder())
        self.refresh()

    def _build_rays(self) -> QGroupBox:
        rays = QGroupBox("Ray table")
        rf = QFormLayout(rays)
        self.rays = QCheckBox("export the calibrated rays")
        self.rays.setChecked(True)
        self.npz, self.csv = QCheckBox("NPZ"), QCheckBox("CSV")
        self.npz.setChecked(True)
        self.frame = QComboBox()
        self.dense = QCheckBox("dense: a ray for every pixel (origin_map, direction_map)")
        self.step = QSpinBox()
        self.step.setRange(1, 64)
        self.step.setValue(8)
        self.step.setSuffix(" px")
        self.step.setToolTip("a parametric model's sparse table holds every n-th pixel; "
                             "a generic model's holds its calibrated pixels")
        rf.addRow(self.rays)
        rf.addRow("Formats", row(self.npz, self.csv))
        rf.addRow("Frame", self.frame)
        rf.addRow("Pixel step", self.step)
        rf.addRow(self.dense)
        return rays

    def _build_model(self) -> QGroupBox:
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
        return model

    def _build_images(self) -> QGroupBox:
        und = QGroupBox("Undistorted images")
        ul = QFormLayout(und)
        self.undistort = QCheckBox("export perspective (undistorted) images")
        self.undistort.setChecked(True)
        self.all_images = QRadioButton("all images")
        self.sel_images = QRadioButton("selected images")
        self.all_images.setChecked(True)
        self.fov = QSpinBox()
        self.fov.setRange(10, 170)
        self.fov.setValue(100)
        self.fov.setSuffix("°")
        self.width_, self.height_ = QSpinBox(), QSpinBox()
        for sb, v in ((self.width_, 800), (self.height_, 600)):
            sb.setRange(16, 8192)
            sb.setValue(v)
        self.use_view = QCheckBox("look the way Perspective views looks")
        self.use_view.setToolTip("undistort to the yaw, pitch, roll and field of view chosen in "
                                 "the Perspective views step (else: the camera's own direction)")
        self.view_note = QLabel()
        self.view_note.setObjectName("hint")
        self.shade = QCheckBox("hatch the part the model does not image (not black)")
        self.shade.setChecked(True)
        self.shade.setToolTip("a generic model images only where grids were seen; the log "
                              "gives each view's imaged fraction")
        self.images = QListWidget()
        self.images.setSelectionMode(QAbstractItemView.SelectionMode.ExtendedSelection)
        self.use_view.toggled.connect(self._show_view)
        ul.addRow(self.undistort)
        ul.addRow("Direction", self.use_view)
        ul.addRow("", self.view_note)
        ul.addRow("Not imaged", self.shade)
        ul.addRow("Images", row(self.all_images, self.sel_images))
        ul.addRow("Field of view", self.fov)
        ul.addRow("Size", row(self.width_, QLabel("×"), self.height_))
        ul.addRow(self.images)
        return und

    def _show_view(self) -> None:
        """The orientation line under the check box; FOV taken from the view when ticked."""
        a = self.presenter.view_angles()
        self.use_view.setEnabled(a is not None)
        if a is None:
            self.use_view.setChecked(False)
            self.view_note.setText("yaw = pitch = roll = 0 (open Perspective views to choose)")
            return
        if self.use_view.isChecked():
            self.fov.setValue(int(round(a["fov"])))
            self.view_note.setText(f"yaw {a['yaw']:.0f}°, pitch {a['pitch']:.0f}°, "
                                   f"roll {a['roll']:.0f}°, FOV {a['fov']:.0f}°")
        else:
            self.view_note.setText("yaw = pitch = roll = 0: the camera's own direction")

    def _browse(self) -> None:
        d = QFileDialog.getExistingDirectory(self, "Export into folder", self.folder.text())
        if d:
            self.folder.setText(d)

    def _default_folder(self) -> None:
        if not self.folder.text() or self.folder.property("auto"):
            self.folder.setText(str(default_folder(self.ctx.state.path)))
            self.folder.setProperty("auto", True)

    def refresh(self) -> None:
        _name, cal = self.presenter.chosen()
        if cal is None:
            self.show_empty("Nothing to export yet: calibrate first (Pose chaining or Model "
                            "comparison) and choose the model to keep.",
                            "Go to Model comparison", lambda: self.ctx.go_to("comparison"))
            return
        self.show_content()
        self._default_folder()
        keep = self.frame.currentData()
        self.frame.clear()
        for label, frame in frame_choices(cal):
            self.frame.addItem(label, frame)
        self.frame.setCurrentIndex(max(self.frame.findData(keep), 0))
        self.model_note.setText(self.presenter.model_note())
        central = cal.kind == "central"
        self.undistort.setEnabled(central)
        if not central:
            self.undistort.setChecked(False)
            self.undistort.setToolTip("a non-central model has no single viewpoint to undistort to")
        self._show_view()
        keep_sel = {it.data(Qt.ItemDataRole.UserRole) for it in self.images.selectedItems()}
        self.images.clear()
        for iid in self.presenter.image_ids():
            it = QListWidgetItem(iid)
            it.setData(Qt.ItemDataRole.UserRole, iid)
            self.images.addItem(it)
            it.setSelected(iid in keep_sel)

    def options(self) -> dict:
        if self.all_images.isChecked():
            ids = [self.images.item(i).data(Qt.ItemDataRole.UserRole) for i in range(self.images.count())]
        else:
            ids = [it.data(Qt.ItemDataRole.UserRole) for it in self.images.selectedItems()]
        a = self.presenter.view_angles() if self.use_view.isChecked() else None
        turn = {k: (a[k] if a else 0.0) for k in ("yaw", "pitch", "roll")}
        return {
            **turn,
            "folder": self.folder.text(), "rays": self.rays.isChecked(),
            "ray_formats": [f for f, w in (("npz", self.npz), ("csv", self.csv)) if w.isChecked()],
            "frame": self.frame.currentData(), "dense": self.dense.isChecked(),
            "step": self.step.value(),
            "model_formats": [f for f, w in (("json", self.json), ("yaml", self.yaml),
                                             ("colmap", self.colmap)) if w.isChecked()],
            "undistort": self.undistort.isChecked() and self.undistort.isEnabled(),
            "images": ids, "fov": float(self.fov.value()), "shade": self.shade.isChecked(),
            "size": [self.width_.value(), self.height_.value()],
        }

    def export(self):
        job = self.presenter.export(self.options())
        if job is not None:
            self.log.clear()
        return job

    @property
    def last_log(self) -> list[str]:
        return self.presenter.last_log

    def badge(self) -> str:
        return self.presenter.badge()

    def gui_state(self) -> dict:
        return {"folder": self.folder.text() if not self.folder.property("auto") else ""}

    def restore_gui_state(self, d: dict) -> None:
        if d.get("folder"):
            self.folder.setText(d["folder"])
            self.folder.setProperty("auto", False)
