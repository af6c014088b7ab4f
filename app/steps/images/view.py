"""Step 1 — Images & target: open images (folder, files, drag-and-drop), choose and
preview the target, run detection in the background (progress, cancel); the coverage
tab maps the detections over the sensor. The session's
images, the target check and the detection are the :class:`ImagesPresenter`'s."""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSize, Qt
from PySide6.QtGui import QIcon, QPixmap
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFileDialog, QFormLayout,
                               QGroupBox, QHBoxLayout, QLabel, QLineEdit, QListWidget,
                               QListWidgetItem, QPushButton, QSpinBox, QSplitter, QTabWidget,
                               QVBoxLayout)

from app.images import IMAGE_SUFFIXES, ImageCache
from app.steps.base import StepPage, column, fill, row
from app.steps.coverage import detections_coverage
from app.steps.coverage_view import CoveragePanel
from app.steps.images.presenter import (ImagesPresenter, detection_summary, spec_fields,
                                        spec_string)
from widgets.run_control import RunControl
from widgets.target_preview import TargetPreview
from widgets.thumbnails import to_qimage

KINDS = [("chessboard", "Chessboard"), ("charuco", "ChArUco board"),
         ("circles", "Circle grid (symmetric)"), ("acircles", "Circle grid (asymmetric)")]
UNITS = ["mm", "cm", "m", "in", ""]
DICTS = ["DICT_4X4_50", "DICT_4X4_100", "DICT_5X5_100", "DICT_6X6_250", "DICT_ARUCO_ORIGINAL"]


class ImagesPage(StepPage):
    key = "images"
    title = "Images & target"

    def __init__(self, ctx, cache: ImageCache, parent=None):
        super().__init__(ctx, parent)
        self.cache = cache
        self.presenter = p = ImagesPresenter(ctx, self)
        self.setAcceptDrops(True)
        split = QSplitter()
        fill(QHBoxLayout(self.content), split, margins=False)
        self.left = QTabWidget()
        self.left.addTab(self._build_images(), "Images")
        self.coverage = CoveragePanel()
        self.left.addTab(self.coverage, "Coverage")
        split.addWidget(self.left)
        self.preview = TargetPreview()
        split.addWidget(column(self._build_target(), (self.preview, 1), self._build_detection())[0])
        split.setSizes([640, 460])

        for w in (self.cols, self.rows, self.size, self.marker):
            w.valueChanged.connect(self._target_changed)
        for w in (self.kind, self.unit, self.dictionary):
            w.currentIndexChanged.connect(self._target_changed)
        self.open_folder_btn.clicked.connect(self.open_folder_dialog)
        self.add_files_btn.clicked.connect(self.add_files_dialog)
        self.remove_btn.clicked.connect(self.remove_selected)
        self.run_control.run_clicked.connect(self.detect)
        self.run_control.bind(p.control)
        p.control.progress.connect(lambda _d, _t, message: message and self.summary.setText(message))
        p.control.failed.connect(lambda m: self.summary.setText(f"Detection failed: {m}"))
        p.control.cancelled.connect(lambda: self.summary.setText(
            "Detection cancelled; the previous results are unchanged."))
        self.empty_button.clicked.connect(self.open_folder_dialog)
        ctx.state.reset.connect(self.refresh_from_state)
        for sig in (ctx.state.matches_changed, ctx.state.chosen_changed):
            sig.connect(lambda _x: self.draw_coverage())
        ctx.state.calibrations_changed.connect(self.draw_coverage)
        self.coverage.cell.valueChanged.connect(self.draw_coverage)
        self.left.currentChanged.connect(lambda _i: self.draw_coverage())
        ctx.state.matches_changed.connect(lambda i: None if i else self.refresh_list())
        self._target_changed()
        self.refresh_from_state()

    def draw_coverage(self) -> None:
        """The detections' coverage with the model in use's calibrated area (on show only)."""
        if self.left.currentWidget() is self.coverage:
            st = self.ctx.state
            self.coverage.show_coverage(detections_coverage(st.matches, st.chosen_calibration()[1],
                                                            self.coverage.cell.value()))

    def _build_images(self):
        self.count_label = QLabel()
        self.list = QListWidget()
        self.list.setIconSize(QSize(96, 64))
        self.list.setViewMode(QListWidget.ViewMode.IconMode)
        self.list.setResizeMode(QListWidget.ResizeMode.Adjust)
        self.list.setGridSize(QSize(124, 96))
        self.list.setSelectionMode(QListWidget.SelectionMode.ExtendedSelection)
        self.open_folder_btn = QPushButton("Open folder…")
        self.add_files_btn = QPushButton("Add files…")
        self.remove_btn = QPushButton("Remove selected")
        hint = QLabel("Tip: drop image files or a folder anywhere on this page.")
        hint.setObjectName("hint")
        return column(self.count_label, (self.list, 1),
                      row(self.open_folder_btn, self.add_files_btn, self.remove_btn, None), hint)[0]

    def _build_target(self) -> QGroupBox:
        box = QGroupBox("Target")
        form = QFormLayout(box)
        self.kind = QComboBox()
        for k, text in KINDS:
            self.kind.addItem(text, k)
        self.cols, self.rows = QSpinBox(), QSpinBox()
        for sb in (self.cols, self.rows):
            sb.setRange(2, 60)
        self.cols.setValue(9)
        self.rows.setValue(6)
        self.size, self.marker = QDoubleSpinBox(), QDoubleSpinBox()
        for sb, v in ((self.size, 25.0), (self.marker, 18.0)):
            sb.setRange(0.001, 10000)
            sb.setDecimals(3)
            sb.setValue(v)
        self.unit = QComboBox()
        for u in UNITS:
            self.unit.addItem(u or "(no unit)", u)
        self.dictionary = QComboBox()
        self.dictionary.addItems(DICTS)
        self.dictionary.setCurrentText("DICT_5X5_100")
        self.grid_label = QLabel("Inner corners")
        self.size_label = QLabel("Square size")
        self.marker_label = QLabel("Marker size")
        self.dict_label = QLabel("Dictionary")
        self.spec = QLineEdit()
        self.spec.setReadOnly(True)
        self.spec_error = QLabel()
        self.spec_error.setObjectName("error")
        form.addRow("Type", self.kind)
        form.addRow(self.grid_label, row(self.cols, QLabel("×"), self.rows))
        form.addRow(self.size_label, row((self.size, 1), self.unit))
        form.addRow(self.marker_label, self.marker)
        form.addRow(self.dict_label, self.dictionary)
        form.addRow("Spec", self.spec)
        form.addRow(self.spec_error)
        return box

    def _build_detection(self) -> QGroupBox:
        det = QGroupBox("Detection")
        self.fallbacks = QCheckBox("Try harder on distorted images (classic detector, upscaling, "
                                   "rectified views)")
        self.fallbacks.setChecked(True)
        self.mirrored = QCheckBox("The optics mirror the image (catadioptric with one mirror)")
        self.run_control = RunControl("Detect target in all images", stacked=True, fmt="%v / %m",
                                      run_stretch=1)
        self.run_control.progress.setTextVisible(True)
        self.run_control.progress.setValue(0)
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        fill(QVBoxLayout(det), self.fallbacks, self.mirrored, self.run_control, self.summary)
        return det

    # --- target chooser ---------------------------------------------------------------------
    def target_spec(self) -> str:
        return spec_string(self.kind.currentData(), self.cols.value(), self.rows.value(),
                           self.size.value(), self.unit.currentData(), self.marker.value(),
                           self.dictionary.currentText())

    def set_target_spec(self, spec: str) -> None:
        f = spec_fields(spec)
        if f is None:
            return
        widgets = (self.kind, self.cols, self.rows, self.size, self.unit, self.marker, self.dictionary)
        for w in widgets:
            w.blockSignals(True)
        idx = self.kind.findData(f["kind"])
        if idx >= 0:
            self.kind.setCurrentIndex(idx)
        self.cols.setValue(f["cols"])
        self.rows.setValue(f["rows"])
        self.size.setValue(f["size"])
        self.unit.setCurrentIndex(max(self.unit.findData(f["unit"]), 0))
        if f["marker"] is not None:
            self.marker.setValue(f["marker"])
        if f["dictionary"]:
            self.dictionary.setCurrentText(f["dictionary"])
        for w in widgets:
            w.blockSignals(False)
        self._target_changed()

    def _target_changed(self) -> None:
        kind = self.kind.currentData()
        charuco = kind == "charuco"
        for w in (self.marker, self.marker_label, self.dictionary, self.dict_label):
            w.setVisible(charuco)
        self.grid_label.setText({"chessboard": "Inner corners", "charuco": "Squares"}.get(kind, "Circles"))
        self.size_label.setText("Circle spacing" if kind in ("circles", "acircles") else "Square size")
        spec = self.target_spec()
        self.spec.setText(spec)
        self.spec_error.setText(self.presenter.set_target(spec))
        self.preview.set_target(kind, self.cols.value(), self.rows.value())

    # --- images ---------------------------------------------------------------------------
    def refresh_from_state(self) -> None:
        spec = self.presenter.target_spec()
        if spec:
            self.set_target_spec(spec)
        opts = self.presenter.detect_settings()
        self.fallbacks.setChecked(bool(opts.get("fallbacks", True)))
        self.mirrored.setChecked(bool(opts.get("mirrored", False)))
        self.refresh_list()

    def refresh_list(self) -> None:
        st = self.ctx.state
        paths = st.image_paths
        if not paths:
            self.show_empty("Start by opening the images of your calibration target: "
                            "a folder, some files, or drop them here.", "Open folder…")
            return
        self.show_content()
        self.list.clear()
        by_path = {im.path: im for im in st.matches.images.values() if im.path}
        for p in paths:
            thumb = self.cache.thumb(p, 120)
            icon = QIcon(QPixmap.fromImage(to_qimage(thumb))) if thumb is not None else QIcon()
            im = by_path.get(p)
            label = Path(p).name + (f"\n{im.detection} · {len(im)} pts" if im else "\nnot detected")
            item = QListWidgetItem(icon, label)
            item.setData(Qt.ItemDataRole.UserRole, p)
            item.setToolTip(p + (f"\n{im.detection}: {im.reason}" if im and im.reason else ""))
            self.list.addItem(item)
        n_det = sum(1 for p in paths if p in by_path)
        self.count_label.setText(f"{len(paths)} images · {n_det} detected")
        self.summary.setText(detection_summary(st.matches))
        self.status_changed.emit()

    def add_paths(self, paths) -> int:
        return self.presenter.add_paths(paths)

    def open_folder_dialog(self) -> None:
        folder = QFileDialog.getExistingDirectory(self, "Open a folder of images")
        if folder:
            self.add_paths([folder])

    def add_files_dialog(self) -> None:
        files, _ = QFileDialog.getOpenFileNames(
            self, "Add images", "", "Images (" + " ".join("*" + s for s in IMAGE_SUFFIXES) + ")")
        if files:
            self.add_paths(files)

    def remove_selected(self) -> None:
        self.presenter.remove_paths({it.data(Qt.ItemDataRole.UserRole) for it in self.list.selectedItems()})

    def dragEnterEvent(self, ev):  # noqa: N802
        if ev.mimeData().hasUrls():
            ev.acceptProposedAction()

    def dropEvent(self, ev):  # noqa: N802
        paths = [u.toLocalFile() for u in ev.mimeData().urls() if u.isLocalFile()]
        if paths:
            self.add_paths(paths)
            ev.acceptProposedAction()

    # --- detection -------------------------------------------------------------------------
    def detect_options(self) -> dict:
        return {"fallbacks": self.fallbacks.isChecked(), "rectify": self.fallbacks.isChecked(),
                "mirrored": self.mirrored.isChecked()}

    def detect(self):
        return self.presenter.detect(self.target_spec(), self.detect_options())

    def cancel(self) -> None:
        self.presenter.cancel()

    def badge(self) -> str:
        return self.presenter.badge()
