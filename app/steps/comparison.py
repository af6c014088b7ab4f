"""Step 4 — Model comparison: every applicable model fitted and cross-validated in the
background; the table with the recommended model marked; for the selected model a
residual histogram and the residual vector field over the image; the user keeps one."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtWidgets import (QCheckBox, QDoubleSpinBox, QHBoxLayout, QLabel, QProgressBar,
                               QPushButton, QSplitter, QVBoxLayout, QWidget)

from app import corelink
from app.images import ImageCache
from app.steps.base import StepPage
from widgets.image_view import ImageCanvas
from widgets.model_table import ModelTable
from widgets.plots import HistogramPlot


DEFAULT_MODELS = ("pinhole", "fisheye", "unified", "generic-central")


def row_of(name: str, cal) -> dict:
    """A table row for a calibration that was not part of a comparison run."""
    s = cal.summary()
    return {"model": name, "kind": s.get("kind"), "rms_px": s.get("rms_px"),
            "median_px": s.get("median_px"), "p95_px": s.get("p95_px"), "cv_rms_px": None,
            "n_params": s.get("params"), "time_s": s.get("time_s")}


class ComparisonPage(StepPage):
    key = "comparison"
    title = "Model comparison"
    refresh_on_show = True

    def __init__(self, ctx, cache: ImageCache, parent=None):
        super().__init__(ctx, parent)
        self.cache = cache
        self.job = None
        self.selected: str | None = None
        lay = QVBoxLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        bar = QHBoxLayout()
        self.run_btn = QPushButton("Compare models")
        self.run_btn.setObjectName("primary")
        self.cancel_btn = QPushButton("Cancel")
        self.cancel_btn.setEnabled(False)
        self.progress = QProgressBar()
        self.choose_btn = QPushButton("Use the selected model")
        bar.addWidget(self.run_btn)
        bar.addWidget(self.cancel_btn)
        bar.addWidget(self.progress, 1)
        bar.addWidget(self.choose_btn)
        lay.addLayout(bar)
        pick = QHBoxLayout()
        pick.addWidget(QLabel("Models:"))
        self.model_boxes: dict[str, QCheckBox] = {}
        try:
            names = corelink.model_names()
        except corelink.Unavailable:
            names = ()
        for name in names:
            cb = QCheckBox(name)
            cb.setChecked(name in DEFAULT_MODELS)
            pick.addWidget(cb)
            self.model_boxes[name] = cb
        pick.addSpacing(16)
        self.cv = QCheckBox("cross-validate (5 folds, slower; needed for a recommendation)")
        self.cv.setChecked(True)
        pick.addWidget(self.cv)
        pick.addStretch(1)
        lay.addLayout(pick)
        split = QSplitter(Qt.Orientation.Vertical)
        top = QWidget()
        tl = QVBoxLayout(top)
        tl.setContentsMargins(0, 0, 0, 0)
        self.table = ModelTable()
        tl.addWidget(self.table, 1)
        self.reason = QLabel()
        self.reason.setWordWrap(True)
        self.reason.setObjectName("verdict")
        tl.addWidget(self.reason)
        split.addWidget(top)
        bottom = QSplitter()
        self.hist = HistogramPlot()
        bottom.addWidget(self.hist)
        field = QWidget()
        fl = QVBoxLayout(field)
        fl.setContentsMargins(0, 0, 0, 0)
        frow = QHBoxLayout()
        self.field_title = QLabel("residual vectors over the image")
        frow.addWidget(self.field_title, 1)
        frow.addWidget(QLabel("arrow scale ×"))
        self.scale = QDoubleSpinBox()
        self.scale.setRange(1, 1000)
        self.scale.setValue(20)
        frow.addWidget(self.scale)
        fl.addLayout(frow)
        self.field = ImageCanvas()
        fl.addWidget(self.field, 1)
        bottom.addWidget(field)
        bottom.setSizes([500, 700])
        split.addWidget(bottom)
        split.setSizes([300, 480])
        lay.addWidget(split, 1)

        self.run_btn.clicked.connect(self.run)
        self.cancel_btn.clicked.connect(lambda: self.job and self.job.cancel())
        self.choose_btn.clicked.connect(lambda: self.choose(self.table.selected_name()))
        self.table.model_selected.connect(self.show_model)
        self.scale.valueChanged.connect(lambda: self.show_model(self.selected))
        ctx.state.reset.connect(self.refresh)
        ctx.state.calibrations_changed.connect(self.refresh)
        ctx.state.chosen_changed.connect(lambda _n: self.refresh())
        ctx.state.matches_changed.connect(lambda i: None if i else self.refresh())
        self.refresh()

    def rows(self) -> list[dict]:
        st = self.ctx.state
        rows = list(st.comparison.rows) if st.comparison is not None else []
        have = {r["model"] for r in rows}
        rows += [row_of(n, c) for n, c in st.calibrations.items() if n not in have]
        return rows

    def refresh(self) -> None:
        st = self.ctx.state
        if not st.matches.images:
            self.show_empty("Detect and review the target first; then compare the models here.",
                            "Go to Images & target", lambda: self.ctx.go_to("images"))
            return
        why = corelink.missing("core.calib.compare", "compare_models", "Model comparison")
        rows = self.rows()
        if not rows and why:
            self.show_empty(why)
            return
        self.show_content()
        self.run_btn.setEnabled(why is None and self.job is None)
        self.run_btn.setToolTip(why or "fit and cross-validate every applicable model")
        rec = st.comparison.recommended if st.comparison is not None else None
        self.table.set_rows(rows, rec, st.chosen)
        parts = []
        if st.comparison is not None:
            parts.append(f"Recommended: <b>{rec or 'none'}</b> — {st.comparison.reason}")
            for name, msg in (st.comparison.failed or {}).items():
                parts.append(f"{name} failed: {msg}")
        else:
            parts.append("Press <i>Compare models</i> to fit and cross-validate every model "
                         "(5 folds) and get a recommendation.")
        if st.chosen:
            parts.append(f"In use: <b>{st.chosen}</b>")
        stale = [n for n in st.calibrations if st.is_stale(n)]
        if stale:
            parts.append("<span style='color:#ffcf70'>⚠ the matches changed since "
                         f"{', '.join(stale)} {'was' if len(stale) == 1 else 'were'} fitted: "
                         "compare again to update</span>")
        self.reason.setText("<br>".join(parts))
        if self.table.selected_name():
            self.show_model(self.table.selected_name())
        self.status_changed.emit()

    def show_model(self, name: str | None) -> None:
        cal = self.ctx.state.calibrations.get(name) if name else None
        self.selected = name
        if cal is None:
            self.hist.clear()
            self.field.clear_lines()
            self.field_title.setText("no residuals for this model (run the comparison)")
            return
        self.hist.set_values(cal.pixel_errors())
        self.hist.setTitle(f"{name}: reprojection residuals", color="#c8ccd4", size="10pt")
        ms = self.ctx.state.matches
        first = next((im for im in ms.accepted() if im.path), None)
        img = self.cache.get(first.path) if first is not None else None
        self.field.set_image(None if img is None else (img * 0.45).astype(np.uint8), keep_view=True)
        self.field.clear_lines()
        origins, vecs = [], []
        for iid, r in cal.residuals_px.items():
            if iid not in ms.images:
                continue
            used = np.asarray(cal.used.get(iid, np.ones(len(r), bool)), bool)
            origins.append(ms[iid].pixels[used])
            vecs.append(np.asarray(r, float)[used])
        if origins:
            self.field.add_vectors(np.vstack(origins), np.vstack(vecs), scale=self.scale.value())
        self.field_title.setText(f"{name}: residual vectors (×{self.scale.value():g}) at every "
                                 "observation, over the first image")

    def choose(self, name: str | None) -> None:
        if not name:
            self.ctx.info("select a model in the table first")
            return
        self.ctx.state.choose(name)
        self.ctx.info(f"using the {name} model")

    def selected_models(self) -> tuple[str, ...]:
        return tuple(n for n, cb in self.model_boxes.items() if cb.isChecked())

    def set_models(self, names, cv: bool = True) -> None:
        for n, cb in self.model_boxes.items():
            cb.setChecked(n in names)
        self.cv.setChecked(cv)

    def run(self):
        if self.job is not None:
            return None
        models, cv = self.selected_models(), self.cv.isChecked()
        if not models:
            self.ctx.error("tick at least one model to compare")
            return None
        ms = self.ctx.state.matches
        self.run_btn.setEnabled(False)
        self.cancel_btn.setEnabled(True)
        self.progress.setRange(0, 0)

        revision = self.ctx.state.revision

        def work(progress, cancel):
            return corelink.compare_models(ms, models, cv=cv, progress=progress, cancel=cancel)

        def end():
            self.job = None
            self.cancel_btn.setEnabled(False)
            self.progress.setRange(0, 1)
            self.progress.setValue(1)
            self.progress.setFormat("done")
            self.run_btn.setEnabled(True)

        def done(report):
            end()
            self.ctx.state.set_comparison(report, dict(report.calibrations), revision)
            self.ctx.info(f"compared {len(report.rows)} models; recommended: {report.recommended}")

        def failed(msg):
            end()
            self.ctx.error(f"model comparison failed: {msg}")

        def progress(d, total, message):
            if total:
                self.progress.setRange(0, total)
                self.progress.setValue(d)
            self.progress.setFormat(message or "%p%")

        self.job = self.ctx.runner.start("Comparing models", work, on_done=done, on_error=failed,
                                         on_cancel=lambda: (end(), self.ctx.info("comparison cancelled")),
                                         on_progress=progress)
        return self.job

    def badge(self) -> str:
        st = self.ctx.state
        if st.chosen:
            return f"using {st.chosen}"
        if st.comparison is not None and st.comparison.recommended:
            return f"★ {st.comparison.recommended}"
        return "not compared"

    def gui_state(self) -> dict:
        return {"models": list(self.selected_models()), "cv": self.cv.isChecked(),
                "selected": self.table.selected_name()}

    def restore_gui_state(self, d: dict) -> None:
        if isinstance(d.get("models"), list):
            self.set_models(d["models"], bool(d.get("cv", True)))
        if d.get("selected"):
            self.table.select_name(d["selected"])
