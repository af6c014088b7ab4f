"""Step 1 — Images & target: open images (folder, files, drag-and-drop), choose and
preview the target, run detection in the background (progress, cancel)."""
from __future__ import annotations

import re
from pathlib import Path

from PySide6.QtCore import QSize, Qt
from PySide6.QtGui import QIcon, QPixmap
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFileDialog, QFormLayout,
                               QGroupBox, QHBoxLayout, QLabel, QLineEdit, QListWidget,
                               QListWidgetItem, QProgressBar, QPushButton, QSpinBox,
                               QSplitter, QVBoxLayout, QWidget)

from app import corelink
from app.images import IMAGE_SUFFIXES, ImageCache, image_files
from app.steps.base import StepPage
from widgets.target_preview import TargetPreview
from widgets.thumbnails import to_qimage

KINDS = [("chessboard", "Chessboard"), ("charuco", "ChArUco board"),
         ("circles", "Circle grid (symmetric)"), ("acircles", "Circle grid (asymmetric)")]
UNITS = ["mm", "cm", "m", "in", ""]
DICTS = ["DICT_4X4_50", "DICT_4X4_100", "DICT_5X5_100", "DICT_6X6_250", "DICT_ARUCO_ORIGINAL"]
_SPEC = re.compile(r"^(\w+):(\d+)x(\d+):([\d.]+)([a-z]*)(?::([\d.]+)([a-z]*))?(?::(\w+))?")


def spec_string(kind: str, cols: int, rows: int, size: float, unit: str,
                marker: float = 0.0, dictionary: str = "") -> str:
    """The core target spec of the chooser's fields (``chessboard:9x6:25mm`` …)."""
    s = f"{size:g}{unit}"
    if kind == "charuco":
        return f"charuco:{cols}x{rows}:{s}:{marker:g}{unit}:{dictionary}"
    return f"{kind}:{cols}x{rows}:{s}"


class ImagesPage(StepPage):
    key = "images"
    title = "Images & target"

    def __init__(self, ctx, cache: ImageCache, parent=None):
        super().__init__(ctx, parent)
        self.cache = cache
        self.job = None
        self.setAcceptDrops(True)
        lay = QHBoxLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        split = QSplitter()
        lay.addWidget(split)

        # images
        left = QWidget()
        ll = QVBoxLayout(left)
        ll.setContentsMargins(0, 0, 0, 0)
        self.count_label = QLabel()
        ll.addWidget(self.count_label)
        self.list = QListWidget()
        self.list.setIconSize(QSize(96, 64))
        self.list.setViewMode(QListWidget.ViewMode.IconMode)
        self.list.setResizeMode(QListWidget.ResizeMode.Adjust)
        self.list.setGridSize(QSize(124, 96))
        self.list.setSelectionMode(QListWidget.SelectionMode.ExtendedSelection)
        ll.addWidget(self.list, 1)
        row = QHBoxLayout()
        self.open_folder_btn = QPushButton("Open folder…")
        self.add_files_btn = QPushButton("Add files…")
        self.remove_btn = QPushButton("Remove selected")
        for b in (self.open_folder_btn, self.add_files_btn, self.remove_btn):
            row.addWidget(b)
        row.addStretch(1)
        ll.addLayout(row)
        hint = QLabel("Tip: drop image files or a folder anywhere on this page.")
        hint.setObjectName("hint")
        ll.addWidget(hint)
        split.addWidget(left)

        # target + detection
        right = QWidget()
        rl = QVBoxLayout(right)
        rl.setContentsMargins(0, 0, 0, 0)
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
        self.size = QDoubleSpinBox()
        self.size.setRange(0.001, 10000)
        self.size.setDecimals(3)
        self.size.setValue(25.0)
        self.unit = QComboBox()
        for u in UNITS:
            self.unit.addItem(u or "(no unit)", u)
        self.marker = QDoubleSpinBox()
        self.marker.setRange(0.001, 10000)
        self.marker.setDecimals(3)
        self.marker.setValue(18.0)
        self.dictionary = QComboBox()
        self.dictionary.addItems(DICTS)
        self.dictionary.setCurrentText("DICT_5X5_100")
        grid = QHBoxLayout()
        grid.addWidget(self.cols)
        grid.addWidget(QLabel("×"))
        grid.addWidget(self.rows)
        self.grid_label = QLabel("Inner corners")
        form.addRow("Type", self.kind)
        form.addRow(self.grid_label, grid)
        self.size_label = QLabel("Square size")
        sz = QHBoxLayout()
        sz.addWidget(self.size, 1)
        sz.addWidget(self.unit)
        form.addRow(self.size_label, sz)
        self.marker_label = QLabel("Marker size")
        form.addRow(self.marker_label, self.marker)
        self.dict_label = QLabel("Dictionary")
        form.addRow(self.dict_label, self.dictionary)
        self.spec = QLineEdit()
        self.spec.setReadOnly(True)
        form.addRow("Spec", self.spec)
        self.spec_error = QLabel()
        self.spec_error.setObjectName("error")
        form.addRow(self.spec_error)
        rl.addWidget(box)
        self.preview = TargetPreview()
        rl.addWidget(self.preview, 1)

        det = QGroupBox("Detection")
        dl = QVBoxLayout(det)
        self.fallbacks = QCheckBox("Try harder on distorted images (classic detector, upscaling, rectified views)")
        self.fallbacks.setChecked(True)
        self.mirrored = QCheckBox("The optics mirror the image (catadioptric with one mirror)")
        dl.addWidget(self.fallbacks)
        dl.addWidget(self.mirrored)
        drow = QHBoxLayout()
        self.detect_btn = QPushButton("Detect target in all images")
        self.detect_btn.setObjectName("primary")
        self.cancel_btn = QPushButton("Cancel")
        self.cancel_btn.setEnabled(False)
        drow.addWidget(self.detect_btn, 1)
        drow.addWidget(self.cancel_btn)
        dl.addLayout(drow)
        self.progress = QProgressBar()
        self.progress.setTextVisible(True)
        self.progress.setFormat("%v / %m")
        self.progress.setValue(0)
        dl.addWidget(self.progress)
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        dl.addWidget(self.summary)
        rl.addWidget(det)
        split.addWidget(right)
        split.setSizes([640, 460])

        for w in (self.cols, self.rows):
            w.valueChanged.connect(self._target_changed)
        for w in (self.size, self.marker):
            w.valueChanged.connect(self._target_changed)
        for w in (self.kind, self.unit, self.dictionary):
            w.currentIndexChanged.connect(self._target_changed)
        self.open_folder_btn.clicked.connect(self.open_folder_dialog)
        self.add_files_btn.clicked.connect(self.add_files_dialog)
        self.remove_btn.clicked.connect(self.remove_selected)
        self.detect_btn.clicked.connect(self.detect)
        self.cancel_btn.clicked.connect(self.cancel)
        self.empty_button.clicked.connect(self.open_folder_dialog)
        ctx.state.reset.connect(self.refresh_from_state)
        ctx.state.matches_changed.connect(lambda i: None if i else self.refresh_list())
        self._target_changed()
        self.refresh_from_state()

    # --- target chooser ---------------------------------------------------------------------
    def target_spec(self) -> str:
        return spec_string(self.kind.currentData(), self.cols.value(), self.rows.value(),
                           self.size.value(), self.unit.currentData(), self.marker.value(),
                           self.dictionary.currentText())

    def set_target_spec(self, spec: str) -> None:
        m = _SPEC.match(spec or "")
        if not m:
            return
        kind, c, r, s, u, mk, _u2, d = m.groups()
        widgets = (self.kind, self.cols, self.rows, self.size, self.unit, self.marker, self.dictionary)
        for w in widgets:
            w.blockSignals(True)
        idx = self.kind.findData(kind)
        if idx >= 0:
            self.kind.setCurrentIndex(idx)
        self.cols.setValue(int(c))
        self.rows.setValue(int(r))
        self.size.setValue(float(s))
        ui = self.unit.findData(u or "")
        self.unit.setCurrentIndex(max(ui, 0))
        if mk:
            self.marker.setValue(float(mk))
        if d:
            self.dictionary.setCurrentText(d)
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
        try:
            corelink.parse_target(spec)
            self.spec_error.setText("")
        except corelink.Unavailable as e:
            self.spec_error.setText(str(e))
        except ValueError as e:
            self.spec_error.setText(str(e))
        self.preview.set_target(kind, self.cols.value(), self.rows.value())
        self.ctx.state.set_setting("target", spec, dirty=bool(self.ctx.state.image_paths))

    # --- images ---------------------------------------------------------------------------
    def refresh_from_state(self) -> None:
        spec = self.ctx.state.settings.get("target") or self.ctx.state.matches.target
        if spec:
            self.set_target_spec(spec)
        opts = self.ctx.state.settings.get("detect_options", {})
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
        if st.matches.images:
            counts: dict[str, int] = {}
            for im in st.matches.images.values():
                counts[im.detection] = counts.get(im.detection, 0) + 1
            self.summary.setText("Last detection: " + ", ".join(f"{n} {k}" for k, n in counts.items())
                                 + f" — target {st.matches.target}")
        else:
            self.summary.setText("Not detected yet.")
        self.status_changed.emit()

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
        self.ctx.info(f"added {len(new)} images")
        return len(new)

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
        gone = {it.data(Qt.ItemDataRole.UserRole) for it in self.list.selectedItems()}
        if gone:
            self.ctx.state.set_images([p for p in self.ctx.state.image_paths if p not in gone])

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

    def detect(self) -> None:
        st = self.ctx.state
        if not st.image_paths:
            self.ctx.error("open some images first")
            return
        if self.job is not None:
            return
        spec = self.target_spec()
        try:
            target = corelink.parse_target(spec)
            options = corelink.detect_options(self.detect_options())
        except (corelink.Unavailable, ValueError) as e:
            self.ctx.error(str(e))
            return
        paths = list(st.image_paths)
        st.set_setting("detect_options", self.detect_options())
        self.progress.setRange(0, len(paths))
        self.progress.setValue(0)
        self.detect_btn.setEnabled(False)
        self.cancel_btn.setEnabled(True)
        self.summary.setText(f"Detecting {spec} in {len(paths)} images…")

        def work(progress, cancel):
            return corelink.detect_images(paths, target, options, progress=progress, cancel=cancel)

        self.job = self.ctx.runner.start(
            f"Detecting {spec}", work, on_done=self._detected, on_error=self._failed,
            on_cancel=self._cancelled, on_progress=self._progress)

    def _progress(self, done, total, message) -> None:
        self.progress.setRange(0, max(total, 1))
        self.progress.setValue(done)
        if message:
            self.summary.setText(message)

    def _end_job(self) -> None:
        self.job = None
        self.detect_btn.setEnabled(True)
        self.cancel_btn.setEnabled(False)

    def _detected(self, ms) -> None:
        self._end_job()
        self.ctx.state.set_matches(ms)
        ok = sum(1 for im in ms.images.values() if im.detection in ("ok", "partial"))
        self.ctx.info(f"target found in {ok} of {len(ms)} images")
        self.refresh_list()

    def _failed(self, message) -> None:
        self._end_job()
        self.summary.setText(f"Detection failed: {message}")
        self.ctx.error(f"detection failed: {message}")

    def _cancelled(self) -> None:
        self._end_job()
        self.summary.setText("Detection cancelled; the previous results are unchanged.")
        self.ctx.info("detection cancelled")

    def cancel(self) -> None:
        if self.job is not None:
            self.job.cancel()

    def badge(self) -> str:
        st = self.ctx.state
        if not st.image_paths:
            return "no images"
        return f"{len(st.image_paths)} images"
