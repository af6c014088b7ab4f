"""Step 3 — Pose chaining: the complete generic calibration as ``core`` records it.

Run a generic calibration (central / axial / non-central) in the background, then
step through its chain (which grids are in after each step, per-grid residual bars),
remove a grid and re-run, flip a grid's side (or, for planar grids, take the mirrored
solution: camera on the −z side of the reference grid), and look at the poses and the
ray bundle in 3D, the grid overlap with the suggested reference, the singular-value
spectrum with its nullity verdict, and the warnings.
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QAbstractItemView, QCheckBox, QComboBox, QHBoxLayout, QHeaderView,
                               QLabel, QListWidget, QProgressBar, QPushButton, QSplitter,
                               QTableWidget, QTableWidgetItem, QVBoxLayout, QWidget)

from app import corelink
from app.steps.base import StepPage
from widgets.plots import BarPlot, MatrixView, SpectrumPlot
from widgets.view3d import RayPoseView, Scene

def short(image_id: str) -> str:
    """An image id without its file extension, for axis labels."""
    stem, dot, ext = str(image_id).rpartition(".")
    return stem if dot and 1 <= len(ext) <= 4 else str(image_id)


def display(text: str) -> str:
    """Core messages for a list widget: combining accents (σ̂) dropped."""
    return text.replace("\u0302", "")


GENERIC = [("generic-central", "generic central"), ("generic-axial", "generic axial"),
           ("generic-noncentral", "generic non-central")]


def build_scene(cal, matches, grids_in=None, max_rays: int = 4000) -> Scene:
    """The 3D scene of a calibration: posed grids and observed rays, coloured by residual.

    grids_in: image ids to draw (default every posed grid); others are left out.
    Ray segments go from the ray origin to the posed target point it observes.
    """
    ids = [i for i in cal.image_ids if grids_in is None or i in grids_in]
    grids, starts, ends, vals = [], [], [], []
    for iid in ids:
        R, t = cal.pose(iid)
        im = matches.images.get(iid)
        if im is None:
            continue
        X = im.points @ np.asarray(R).T + np.asarray(t)
        grids.append(X)
        used = np.asarray(cal.used.get(iid, im.active_mask), bool)
        if not used.any():
            continue
        o, _d = cal.model.unproject(im.pixels[used])
        res = cal.residuals_px.get(iid)
        r = (np.linalg.norm(np.asarray(res, float)[used], axis=1) if res is not None
             else np.full(used.sum(), np.nan))
        starts.append(o)
        ends.append(X[used])
        vals.append(r)
    if starts:
        a, b, v = np.vstack(starts), np.vstack(ends), np.concatenate(vals)
        if len(a) > max_rays:
            keep = np.linspace(0, len(a) - 1, max_rays).astype(int)
            a, b, v = a[keep], b[keep], v[keep]
    else:
        a = b = np.zeros((0, 3))
        v = np.zeros(0)
    center = axis = None
    kind = getattr(cal.model, "kind", "")
    if kind == "central":
        c = getattr(cal.model, "center", None)
        center = np.zeros(3) if c is None else np.asarray(c, float)
    elif kind == "axial" and getattr(cal.model, "axis_point", None) is not None:
        d = np.asarray(cal.model.axis_dir, float)
        axis = (np.asarray(cal.model.axis_point, float), d / np.linalg.norm(d))
    return Scene(grids=grids, labels=[short(i) for i in ids], ray_starts=a, ray_ends=b,
                 ray_values=v, center=center, axis=axis)


class ChainingPage(StepPage):
    key = "chaining"
    title = "Pose chaining"
    refresh_on_show = True

    def __init__(self, ctx, parent=None):
        super().__init__(ctx, parent)
        self.job = None
        self.step_index = -1
        self.excluded: set[str] = set()
        self.flips: set[str] = set()
        self.mirror = False
        self.reference: str | None = None
        lay = QHBoxLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        split = QSplitter()
        lay.addWidget(split)

        # controls, steps and grids
        left = QWidget()
        ll = QVBoxLayout(left)
        ll.setContentsMargins(0, 0, 0, 0)
        row = QHBoxLayout()
        self.model = QComboBox()
        for name, text in GENERIC:
            self.model.addItem(text, name)
        self.run_btn = QPushButton("Calibrate")
        self.run_btn.setObjectName("primary")
        self.cancel_btn = QPushButton("Cancel")
        self.cancel_btn.setEnabled(False)
        row.addWidget(self.model, 1)
        row.addWidget(self.run_btn)
        row.addWidget(self.cancel_btn)
        ll.addLayout(row)
        self.progress = QProgressBar()
        self.progress.setFormat("%p%")
        ll.addWidget(self.progress)
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        ll.addWidget(self.summary)
        nav = QHBoxLayout()
        self.prev_btn = QPushButton("◀ Previous step")
        self.next_btn = QPushButton("Add next grid ▶")
        self.all_btn = QPushButton("Final ▶▶")
        for b in (self.prev_btn, self.next_btn, self.all_btn):
            nav.addWidget(b)
        ll.addLayout(nav)
        self.steps = QListWidget()
        self.steps.setWordWrap(True)
        ll.addWidget(self.steps, 2)
        self.grids = QTableWidget(0, 4)
        self.grids.setHorizontalHeaderLabels(["grid", "use", "flip", "ray–point RMS"])
        self.grids.verticalHeader().setVisible(False)
        self.grids.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.grids.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.grids.horizontalHeader().setSectionResizeMode(0, QHeaderView.ResizeMode.Stretch)
        for c in (1, 2, 3):
            self.grids.horizontalHeader().setSectionResizeMode(c, QHeaderView.ResizeMode.ResizeToContents)
        ll.addWidget(self.grids, 2)
        grow = QHBoxLayout()
        self.remove_btn = QPushButton("Remove && re-run")
        self.restore_btn = QPushButton("Use all")
        self.ref_btn = QPushButton("Make reference")
        self.flip_btn = QPushButton("Flip side")
        for b in (self.remove_btn, self.restore_btn, self.ref_btn, self.flip_btn):
            grow.addWidget(b)
        ll.addLayout(grow)
        self.flip_note = QLabel()
        self.flip_note.setObjectName("hint")
        self.flip_note.setWordWrap(True)
        ll.addWidget(self.flip_note)
        self.mirror_box = QCheckBox("Mirror: camera on the −z side of the reference grid")
        self.mirror_box.setToolTip("Planar grids have two mirror-image solutions (spec §1); "
                                   "by default the camera is on the +z side of the reference grid")
        ll.addWidget(self.mirror_box)
        split.addWidget(left)

        # 3D + residual bars
        center = QSplitter(Qt.Orientation.Vertical)
        self.view3d = RayPoseView()
        center.addWidget(self.view3d)
        self.bars = BarPlot("ray–point RMS per grid after this step", "RMS (target units)")
        center.addWidget(self.bars)
        center.setSizes([560, 240])
        split.addWidget(center)

        # overlap, spectrum, warnings
        right = QSplitter(Qt.Orientation.Vertical)
        ov = QWidget()
        ol = QVBoxLayout(ov)
        ol.setContentsMargins(0, 0, 0, 0)
        self.overlap = MatrixView()
        ol.addWidget(self.overlap, 1)
        self.reference_label = QLabel()
        self.reference_label.setWordWrap(True)
        ol.addWidget(self.reference_label)
        right.addWidget(ov)
        sp = QWidget()
        sl = QVBoxLayout(sp)
        sl.setContentsMargins(0, 0, 0, 0)
        self.spectrum = SpectrumPlot()
        sl.addWidget(self.spectrum, 1)
        self.verdict = QLabel()
        self.verdict.setObjectName("verdict")
        self.verdict.setWordWrap(True)
        sl.addWidget(self.verdict)
        right.addWidget(sp)
        wl = QWidget()
        wll = QVBoxLayout(wl)
        wll.setContentsMargins(0, 0, 0, 0)
        wll.addWidget(QLabel("Warnings"))
        self.warnings = QListWidget()
        self.warnings.setWordWrap(True)
        wll.addWidget(self.warnings, 1)
        right.addWidget(wl)
        split.addWidget(right)
        split.setSizes([330, 700, 330])

        self.run_btn.clicked.connect(self.run)
        self.cancel_btn.clicked.connect(lambda: self.job and self.job.cancel())
        self.prev_btn.clicked.connect(lambda: self.set_step(self.step_index - 1))
        self.next_btn.clicked.connect(lambda: self.set_step(self.step_index + 1))
        self.all_btn.clicked.connect(lambda: self.set_step(len(self.calibration().steps) - 1
                                                           if self.calibration() else -1))
        self.steps.currentRowChanged.connect(self.set_step)
        self.remove_btn.clicked.connect(self.remove_selected)
        self.restore_btn.clicked.connect(self.use_all)
        self.flip_btn.clicked.connect(self.flip_selected)
        self.mirror_box.toggled.connect(self.set_mirror)
        self.ref_btn.clicked.connect(self.reference_selected)
        self.model.currentIndexChanged.connect(self.refresh)
        ctx.state.reset.connect(self._reset)
        ctx.state.calibrations_changed.connect(self.refresh)
        ctx.state.matches_changed.connect(lambda i: None if i else self.refresh())
        self.refresh()

    # --- state --------------------------------------------------------------------------------
    def model_name(self) -> str:
        return self.model.currentData()

    def calibration(self):
        return self.ctx.state.calibrations.get(self.model_name())

    def _reset(self) -> None:
        chain = self.ctx.state.settings.get("chain", {})
        self.excluded = set(chain.get("excluded", ()))
        self.flips = set(chain.get("flips", ()))
        self.mirror = bool(chain.get("mirror", False))
        self.mirror_box.blockSignals(True)
        self.mirror_box.setChecked(self.mirror)
        self.mirror_box.blockSignals(False)
        self.reference = chain.get("reference")
        i = self.model.findData(chain.get("model"))
        if i >= 0:
            self.model.setCurrentIndex(i)
        self.step_index = -1
        self.refresh()

    def _save_settings(self) -> None:
        self.ctx.state.set_setting("chain", {"model": self.model_name(),
                                             "excluded": sorted(self.excluded),
                                             "flips": sorted(self.flips),
                                             "mirror": self.mirror,
                                             "reference": self.reference})

    def _side_controls(self) -> None:
        """Flip side / mirror: for a calibration of planar grids, when no job runs."""
        can_flip = corelink.accepts(self.model_name(), "flips")
        cal = self.calibration()
        ready = cal is not None and bool(cal.info.get("planar", False)) and self.job is None
        self.flip_btn.setEnabled(can_flip and ready)
        self.flip_note.setText(
            "Side of each grid: chosen by the same-half-ray rule; select a grid and flip it to "
            "override it (flipped again, it returns to the automatic side)."
            if can_flip else
            "Side of each grid: chosen automatically by the same-half-ray rule "
            "(this build's core takes no manual flips).")
        self.mirror_box.setEnabled(corelink.accepts(self.model_name(), "mirror") and ready)

    def refresh(self) -> None:
        ms = self.ctx.state.matches
        why = corelink.missing("core.calib.chain", "calibrate_generic", "Generic calibration")
        n = len(ms.accepted()) if ms.images else 0
        if not ms.images:
            self.show_empty("Detect the target first (Images & target), then review the detections.",
                            "Go to Images & target", lambda: self.ctx.go_to("images"))
            return
        if n < 3:
            self.show_empty(f"Generic calibration needs at least 3 usable images; there are {n}. "
                            "Restore rejected images or add more in Images & target.",
                            "Go to Detection review", lambda: self.ctx.go_to("review"))
            return
        self.show_content()
        self.run_btn.setEnabled(why is None and self.job is None)
        self.run_btn.setToolTip(why or "")
        self._side_controls()
        cal = self.calibration()
        if cal is None:
            self.summary.setText(why or f"Not calibrated yet with the {self.model.currentText()} "
                                        "model: press Calibrate.")
            self.steps.clear()
            self.view3d.set_scene(Scene())
            self.bars.set_bars([], [])
            self._fill_grids(None, None)
            self._fill_diagnostics(None)
            return
        self.summary.setText(
            f"{self.model.currentText()}: {len(cal.image_ids)} grids posed, "
            f"reprojection RMS {cal.rms_px():.3f} px, ray–point RMS {cal.ray_point_rms():.4g}, "
            f"{cal.time_s:.1f} s"
            + ("<br><span style='color:#ffcf70'>⚠ the matches changed since: press Calibrate "
               "to update</span>" if self.ctx.state.is_stale(self.model_name()) else ""))
        self.steps.blockSignals(True)
        self.steps.clear()
        for s in cal.steps:
            rms = f" · {s.reproj_rms_px:.3f} px" if s.reproj_rms_px is not None else ""
            grids = ", ".join(short(i) for i in s.image_ids)
            self.steps.addItem(display(f"{s.index}. {s.action}{': ' + grids if grids else ''}{rms}"
                                       f"\n   {s.message}"))
        self.steps.blockSignals(False)
        self._fill_diagnostics(cal)
        last = len(cal.steps) - 1
        self.set_step(last if self.step_index < 0 or self.step_index > last else self.step_index)

    def set_step(self, index: int) -> None:
        cal = self.calibration()
        if cal is None or not cal.steps:
            self.step_index = -1
            if cal is not None:
                self._show_state(cal, None)
            return
        index = max(0, min(index, len(cal.steps) - 1))
        self.step_index = index
        if self.steps.currentRow() != index:
            self.steps.blockSignals(True)
            self.steps.setCurrentRow(index)
            self.steps.blockSignals(False)
        self.prev_btn.setEnabled(index > 0)
        self.next_btn.setEnabled(index < len(cal.steps) - 1)
        self._show_state(cal, cal.steps[index])

    def current_step(self):
        cal = self.calibration()
        if cal is None or not (0 <= self.step_index < len(cal.steps)):
            return None
        return cal.steps[self.step_index]

    def rms_at(self, cal, index: int) -> dict:
        """Per-grid ray–point RMS after step ``index``: that step's figures, or the latest
        step before it that recorded some (remove / outlier steps record none)."""
        rms: dict = {}
        for s in cal.steps[:index + 1]:
            if s.rms_per_grid:
                rms = dict(s.rms_per_grid)
        return rms

    def _show_state(self, cal, step) -> None:
        grids_in = list(step.grids_in) if step is not None else list(cal.image_ids)
        rms = self.rms_at(cal, self.step_index) if step is not None else {}
        new = set(step.image_ids) if step is not None else set()
        self.bars.set_bars([short(g) for g in grids_in], [rms.get(g, np.nan) for g in grids_in],
                           highlight={i for i, g in enumerate(grids_in) if g in new})
        scene = build_scene(cal, self.ctx.state.matches, set(grids_in))
        scene.highlight = {i for i, g in enumerate(scene.labels) if g in new}
        self.view3d.set_scene(scene)
        self._fill_grids(cal, step)

    def _fill_grids(self, cal, step) -> None:
        ms = self.ctx.state.matches
        ids = [im.image_id for im in ms.accepted()]
        rms = self.rms_at(cal, self.step_index) if step is not None else {}
        self.grids.setRowCount(len(ids))
        for r, iid in enumerate(ids):
            used = iid not in self.excluded
            role = " (reference)" if cal is not None and cal.info.get("reference") == iid else ""
            cells = [short(iid) + role, "yes" if used else "removed", "flipped" if iid in self.flips else "",
                     f"{rms[iid]:.4g}" if iid in rms else ("not posed" if cal and iid not in cal.image_ids else "")]
            for c, text in enumerate(cells):
                it = QTableWidgetItem(text)
                it.setData(Qt.ItemDataRole.UserRole, iid)
                if not used:
                    it.setForeground(Qt.GlobalColor.gray)
                self.grids.setItem(r, c, it)

    def _fill_diagnostics(self, cal) -> None:
        info = dict(cal.info) if cal is not None else {}
        ov = info.get("overlap")
        ids = [str(x) for x in info.get("overlap_ids", cal.image_ids if cal else [])]
        sugg = info.get("suggested_reference")
        ref = info.get("reference")
        mark = ids.index(sugg) if sugg in ids else None
        if ov is not None:
            self.overlap.set_matrix(np.asarray(ov, float), [short(i) for i in ids], mark)
        else:
            self.overlap.set_matrix(np.zeros((0, 0)), [])
        text = []
        if sugg is not None:
            text.append(f"suggested reference grid: <b>{short(sugg)}</b> (overlaps the most others; "
                        "framed in the matrix)")
        if ref is not None:
            text.append(f"reference used: <b>{short(ref)}</b>" + (" (your choice)" if ref == self.reference else ""))
        self.reference_label.setText("<br>".join(text) if text else
                               ("" if cal is None else "the core reported no overlap figures"))
        kind = self.model_name().split("-", 1)[1]
        own = f"{kind}_singular_values"  # the requested system, when the core fell back
        sv = info.get(own, info.get("singular_values"))
        nullity = info.get(f"{kind}_nullity", info.get("nullity"))
        self.spectrum.set_values(np.asarray(sv, float) if sv is not None else [], int(nullity or 0))
        verdict = info.get("verdict")
        if cal is None:
            self.verdict.setText("")
        elif sv is None:
            self.verdict.setText(f"no linear-system spectrum: {info.get('init_method', 'start')}"
                                 f"<br>{info.get('pipeline', '')}" if "pushbroom" in info else
                                 "the core recorded no linear-system spectrum for this model")
        elif verdict:
            look = {"near-central": "central (or nearly central)"}.get(verdict, verdict.replace("noncentral", "non-central"))
            self.verdict.setText(f"{kind} linear system, nullity {nullity}: data <b>look {look}</b>"
                                 f"<br>{info.get('pipeline', '')}")
        else:
            self.verdict.setText(f"central linear system ({info.get('init_method', 'linear')}), nullity "
                                 f"{nullity}. Run the axial or non-central model to test whether the "
                                 "data look non-central.")
        self.warnings.clear()
        for w in (cal.warnings if cal is not None else ()):
            self.warnings.addItem("⚠ " + w)
        if cal is not None and not cal.warnings:
            self.warnings.addItem("no warnings")

    # --- actions -------------------------------------------------------------------------------
    def selected_grid(self) -> str | None:
        rows = self.grids.selectionModel().selectedRows()
        if not rows:
            return None
        return self.grids.item(rows[0].row(), 0).data(Qt.ItemDataRole.UserRole)

    def remove_selected(self):
        g = self.selected_grid()
        if g is None:
            self.ctx.info("select a grid in the table first")
            return None
        self.excluded.add(g)
        self._save_settings()
        return self.run()

    def use_all(self):
        if self.excluded:
            self.excluded.clear()
            self.reference = None
            self._save_settings()
            return self.run()
        return None

    def reference_selected(self):
        g = self.selected_grid()
        if g is None:
            self.ctx.info("select a grid in the table first")
            return None
        self.reference = g
        self.excluded.discard(g)
        self._save_settings()
        return self.run()

    def flip_selected(self):
        g = self.selected_grid()
        if g is None:
            self.ctx.info("select a grid in the table first")
            return None
        self.flips ^= {g}
        self._save_settings()
        return self.run()

    def set_mirror(self, on: bool):
        self.mirror = bool(on)
        self._save_settings()
        return self.run() if self.calibration() is not None else None

    def run(self):
        if self.job is not None:
            return None
        ms = self.ctx.state.matches
        name = self.model_name()
        exclude = tuple(sorted(self.excluded))
        flips = tuple(sorted(f for f in self.flips if f in ms.images))
        mirror = self.mirror
        reference = self.reference if self.reference not in self.excluded else None
        self._save_settings()
        self.run_btn.setEnabled(False)
        self.cancel_btn.setEnabled(True)
        self.flip_btn.setEnabled(False)
        self.mirror_box.setEnabled(False)
        self.progress.setRange(0, 0)
        self.summary.setText(f"Calibrating {self.model.currentText()}…")

        revision = self.ctx.state.revision

        def work(progress, cancel):
            return corelink.calibrate(ms, name, exclude=exclude, progress=progress, cancel=cancel,
                                      flips=flips, mirror=mirror, reference=reference)

        def end():
            self.job = None
            self.cancel_btn.setEnabled(False)
            self.progress.setRange(0, 1)
            self.progress.setValue(1)
            self.run_btn.setEnabled(True)
            self._side_controls()

        def done(cal):
            end()
            self.step_index = -1
            self.ctx.state.set_calibration(name, cal, revision)
            self.ctx.info(f"{name}: RMS {cal.rms_px():.3f} px over {len(cal.image_ids)} grids")

        def failed(msg):
            end()
            self.summary.setText(f"Calibration failed: {msg}")
            self.ctx.error(f"calibration failed: {msg}")

        def cancelled():
            end()
            self.summary.setText("Calibration cancelled.")

        def progress(done_, total, message):
            if total > 0:
                self.progress.setRange(0, total)
                self.progress.setValue(done_)
            if message:
                self.summary.setText(message)

        self.job = self.ctx.runner.start(f"Calibrating {name}", work, on_done=done, on_error=failed,
                                         on_cancel=cancelled, on_progress=progress)
        return self.job

    def badge(self) -> str:
        cal = self.calibration()
        return f"RMS {cal.rms_px():.2f} px" if cal is not None else "not calibrated"

    def gui_state(self) -> dict:
        return {"step": self.step_index}

    def restore_gui_state(self, d: dict) -> None:
        if isinstance(d.get("step"), int):
            self.set_step(d["step"])
