"""Model comparison, the state and the calls: which models to fit, with or without
cross-validation, the background run of ``core.calib.compare.compare_models``, the
table rows and the residuals of the selected model.

    p = ComparisonPresenter(ctx)
    p.set_models(("pinhole", "generic-central"), cv=False)
    p.run()                      # a JobControl job; the report lands in ctx.state.comparison
    p.choose("pinhole")          # the model the later steps use
"""
from __future__ import annotations

import html

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.job_control import JobControl
from core.calib.compare import MODELS, compare_models

DEFAULT_MODELS = ("pinhole", "fisheye", "unified", "generic-central")


def row_of(name: str, cal) -> dict:
    """A table row for a calibration that was not part of a comparison run."""
    s = cal.summary()
    return {"model": name, "kind": s.get("kind"), "rms_px": s.get("rms_px"),
            "median_px": s.get("median_px"), "p95_px": s.get("p95_px"), "cv_rms_px": None,
            "n_params": s.get("params"), "time_s": s.get("time_s")}


class ComparisonPresenter(QObject):
    """Signals: ``changed`` (the models or cross-validation choice); the run's are those
    of ``control`` (``finished(Comparison)``, ``failed(message)`` …)."""

    changed = Signal()

    def __init__(self, ctx, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        self.control = JobControl(ctx.runner, self)
        self.model_names: tuple[str, ...] = tuple(MODELS)
        self.models: tuple[str, ...] = tuple(n for n in MODELS if n in DEFAULT_MODELS)
        self.cv = True
        self._revision = 0
        self.control.finished.connect(self._compared)
        self.control.failed.connect(lambda m: self.ctx.error(f"model comparison failed: {m}"))
        self.control.cancelled.connect(lambda: self.ctx.info("comparison cancelled"))

    def set_models(self, names, cv: bool | None = None) -> None:
        self.models = tuple(n for n in self.model_names if n in names)
        if cv is not None:
            self.cv = bool(cv)
        self.changed.emit()

    def rows(self) -> list[dict]:
        """The comparison's report rows, then a row for every other calibration."""
        st = self.ctx.state
        rows = list(st.comparison.rows) if st.comparison is not None else []
        have = {r["model"] for r in rows}
        rows += [row_of(n, c) for n, c in st.calibrations.items() if n not in have]
        return rows

    def summary_lines(self) -> list[str]:
        """The sentences under the table: recommendation, failures, model in use, staleness."""
        st = self.ctx.state
        parts = []
        if st.comparison is not None:
            parts.append(f"Recommended: <b>{st.comparison.recommended or 'none'}</b> — "
                         f"{st.comparison.reason}")
            for name, msg in (st.comparison.failed or {}).items():
                parts.append(f"{name} failed: {msg}")
            for name, why in (getattr(st.comparison, "ineligible", None) or {}).items():
                parts.append(f"<span style='color:#ffcf70'>⚠ {name} is not recommended: "
                             f"{why}</span>")
            for r in st.comparison.rows:
                over = [w for w in r.get("warnings") or () if str(w).startswith("overfits")]
                if over:
                    parts.append(f"<span style='color:#ffcf70'>⚠ {r['model']} {over[0]}</span>")
        else:
            parts.append("Press <i>Compare models</i> to fit and cross-validate every model "
                         "(5 folds) and get a recommendation.")
        parts += self.warning_lines()
        if st.chosen:
            how = {"user": "your choice", "recommended": "the recommended model",
                   "first": "the only model calibrated when none was in use"}.get(st.chosen_by, "")
            parts.append(f"In use: <b>{st.chosen}</b>" + (f" ({how})" if how else ""))
        elif st.calibrations:
            parts.append("In use: <b>none</b> — select a model and press "
                         "<i>Use the selected model</i>")
        stale = [n for n in st.calibrations if st.is_stale(n)]
        if stale:
            parts.append("<span style='color:#ffcf70'>⚠ the matches changed since "
                         f"{', '.join(stale)} {'was' if len(stale) == 1 else 'were'} fitted: "
                         "compare again to update</span>")
        return parts

    def warning_lines(self) -> list[str]:
        """One line per warning of every calibration (degenerate configurations,
        undetermined parameters, too little data: docs/algorithms.md §10.4), the
        recommended model's first."""
        st = self.ctx.state
        rec = st.comparison.recommended if st.comparison is not None else None
        names = sorted(st.calibrations, key=lambda n: n != rec)
        return [f"<span style='color:#ffcf70'>⚠ {html.escape(n)}: {html.escape(w)}</span>"
                for n in names for w in st.calibrations[n].warnings]

    def residual_images(self, name: str | None) -> list[str]:
        """The images with residuals under calibration ``name`` (in the set's order)."""
        cal = self.ctx.state.calibrations.get(name) if name else None
        if cal is None:
            return []
        return [iid for iid in self.ctx.state.matches.ids() if iid in cal.residuals_px]

    def residual_field(self, name: str | None, image_id: str | None = None):
        """(residual lengths px of every observation (N,), observed pixels (M, 2) and
        residual vectors px (M, 2) of image ``image_id`` (None: the first with residuals),
        that image's path or None, its id); None when there is no such calibration."""
        cal = self.ctx.state.calibrations.get(name) if name else None
        if cal is None:
            return None
        ids = self.residual_images(name)
        iid = image_id if image_id in ids else (ids[0] if ids else None)
        if iid is None:
            return cal.pixel_errors(), np.zeros((0, 2)), np.zeros((0, 2)), None, None
        im, r = self.ctx.state.matches[iid], np.asarray(cal.residuals_px[iid], float)
        used = np.asarray(cal.used.get(iid, np.ones(len(r), bool)), bool)
        return cal.pixel_errors(), im.pixels[used], r[used], im.path, iid

    def knot_curve(self, name: str | None):
        """The smooth model's choice of size: (knots across (n,), inner CV RMS px (n,), the
        control points chosen (nx, ny)); None for other models or when the knots were
        given, not chosen."""
        cal = self.ctx.state.calibrations.get(name) if name else None
        curve = getattr(getattr(cal, "record", None), "cv_curve", None)
        if not curve:
            return None
        knots = sorted(curve)
        return (np.array(knots, float), np.array([curve[k] for k in knots], float),
                tuple(int(k) for k in cal.record.knots))

    def choose(self, name: str | None) -> None:
        if not name:
            self.ctx.info("select a model in the table first")
            return
        self.ctx.state.choose(name)
        self.ctx.info(f"using the {name} model")

    def run(self):
        """Fit (and cross-validate) the ticked models in the background; None if refused."""
        if self.control.busy():
            return None
        models, cv = self.models, self.cv
        if not models:
            self.ctx.error("tick at least one model to compare")
            return None
        ms = self.ctx.state.matches
        self._revision = self.ctx.state.revision

        def work(progress, cancel):
            return compare_models(ms, models, image_size=ms.image_size, cv=cv,
                                  progress=progress, cancel=cancel)

        return self.control.start("Comparing models", work)

    def _compared(self, report) -> None:
        self.ctx.state.set_comparison(report, dict(report.calibrations), self._revision)
        self.ctx.info(f"compared {len(report.rows)} models; recommended: {report.recommended}")

    def badge(self) -> str:
        st = self.ctx.state
        if st.chosen:
            return f"using {st.chosen}"
        if st.comparison is not None and st.comparison.recommended:
            return f"★ {st.comparison.recommended}"
        return "not compared"
