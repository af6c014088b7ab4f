"""Pose chaining, the state and the calls: which generic model, which grids are used,
flipped or the reference, the mirror option, the chain step on show, and the
background run of ``core.calib.chain.calibrate_generic``.

    p = ChainingPresenter(ctx)          # ctx: app.steps.base.Context
    p.control.finished.connect(...)     # or read ctx.state.calibrations afterwards
    p.run()                             # a JobControl job; None while one runs
    p.set_step(0)                       # the chain after its first step

Settings (model, excluded, flips, mirror, reference) live in the session's
``settings["chain"]`` and come back with it (``state.reset``).
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.job_control import JobControl
from app.steps.chaining.scene import scene_fields, short
from core.calib.chain import calibrate_generic

GENERIC = (("generic-central", "generic central"), ("generic-axial", "generic axial"),
           ("generic-noncentral", "generic non-central"))
#: models whose calibration takes the side options ``flips`` and ``mirror`` (all the
#: generic ones: ``calibrate_generic``)
SIDE_OPTION_MODELS = frozenset(name for name, _text in GENERIC)


def rms_at(cal, index: int) -> dict:
    """Per-grid ray–point RMS after step ``index``: that step's figures, or the latest
    step before it that recorded some (remove / outlier steps record none)."""
    rms: dict = {}
    for s in cal.steps[:index + 1]:
        if s.rms_per_grid:
            rms = dict(s.rms_per_grid)
    return rms


class ChainingPresenter(QObject):
    """Signals: ``changed`` (settings: redraw all), ``step_changed(int)``; the run's
    ``busy_changed`` / ``progress`` / ``finished(calibration)`` / ``failed(message)`` /
    ``cancelled`` are those of ``control`` (a :class:`JobControl`)."""

    changed = Signal()
    step_changed = Signal(int)

    def __init__(self, ctx, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        self.control = JobControl(ctx.runner, self)
        self.model_name = GENERIC[0][0]
        self.step_index = -1
        self.excluded: set[str] = set()
        self.flips: set[str] = set()
        self.mirror = False
        self.reference: str | None = None
        self._revision = 0
        self.control.finished.connect(self._calibrated)
        self.control.failed.connect(lambda m: self.ctx.error(f"calibration failed: {m}"))
        ctx.state.reset.connect(self._reset)

    # --- state ---------------------------------------------------------------------------
    @property
    def job(self):
        return self.control.job

    def calibration(self):
        return self.ctx.state.calibrations.get(self.model_name)

    def n_usable(self) -> int:
        ms = self.ctx.state.matches
        return len(ms.accepted()) if ms.images else 0

    def stale(self) -> bool:
        return self.ctx.state.is_stale(self.model_name)

    def takes_side_options(self) -> bool:
        """Does the model's calibration take ``flips`` and ``mirror``?"""
        return self.model_name in SIDE_OPTION_MODELS

    def sides_ready(self) -> bool:
        """Flip side / mirror apply: a calibration of planar grids, and no job runs."""
        cal = self.calibration()
        return (self.takes_side_options() and cal is not None
                and bool(cal.info.get("planar", False)) and self.job is None)

    def set_model(self, name: str) -> None:
        if name != self.model_name:
            self.model_name = name
            self.changed.emit()

    def _reset(self) -> None:
        chain = self.ctx.state.settings.get("chain", {})
        self.excluded = set(chain.get("excluded", ()))
        self.flips = set(chain.get("flips", ()))
        self.mirror = bool(chain.get("mirror", False))
        self.reference = chain.get("reference")
        if chain.get("model") in SIDE_OPTION_MODELS:
            self.model_name = chain["model"]
        self.step_index = -1
        self.changed.emit()

    def _save_settings(self) -> None:
        self.ctx.state.set_setting("chain", {"model": self.model_name,
                                             "excluded": sorted(self.excluded),
                                             "flips": sorted(self.flips),
                                             "mirror": self.mirror,
                                             "reference": self.reference})

    # --- the chain step on show ------------------------------------------------------------
    def set_step(self, index: int) -> int:
        """Show the chain after step ``index`` (clamped); -1 when there is no chain."""
        cal = self.calibration()
        self.step_index = -1 if cal is None or not cal.steps else max(0, min(index, len(cal.steps) - 1))
        self.step_changed.emit(self.step_index)
        return self.step_index

    def latest_step(self) -> int:
        """The step to show after a redraw: the one on show, else the last."""
        cal = self.calibration()
        last = len(cal.steps) - 1 if cal is not None else -1
        return last if self.step_index < 0 or self.step_index > last else self.step_index

    def current_step(self):
        cal = self.calibration()
        if cal is None or not (0 <= self.step_index < len(cal.steps)):
            return None
        return cal.steps[self.step_index]

    def step_state(self):
        """(grid ids in, in the grid table's order, per-grid ray–point RMS, ids new at this
        step, 3D scene fields with ``highlight`` = indices of the new grids) of the step on
        show (every posed grid, no figures, when no step is)."""
        cal, step = self.calibration(), self.current_step()
        grids_in = self.table_order(step.grids_in if step is not None else cal.image_ids)
        rms = rms_at(cal, self.step_index) if step is not None else {}
        new = set(step.image_ids) if step is not None else set()
        labels = self.grid_labels()
        return grids_in, rms, new, scene_fields(cal, self.ctx.state.matches, set(grids_in), new,
                                                labels=labels)

    def table_order(self, ids) -> list[str]:
        """``ids`` in the order of the grid table (the match set's)."""
        pos = {iid: k for k, iid in enumerate(self.ctx.state.matches.ids())}
        return sorted((str(i) for i in ids), key=lambda i: pos.get(i, len(pos)))

    def grid_labels(self, most_names: int = 12) -> dict[str, str]:
        """Image id -> its label in the plots: the short name while there are at most
        ``most_names`` grids in the table, else its row number there (1-based)."""
        ids = [r[0] for r in self.grid_rows()]
        if len(ids) <= most_names:
            return {iid: short(iid) for iid in ids}
        return {iid: str(k + 1) for k, iid in enumerate(ids)}

    def grid_rows(self) -> list[tuple[str, bool, bool, str | None, bool, bool]]:
        """One row per accepted image: (id, used, flipped, RMS text or None, is the
        reference, posed)."""
        cal = self.calibration()
        rms = rms_at(cal, self.step_index) if self.current_step() is not None else {}
        rows = []
        for im in self.ctx.state.matches.accepted():
            iid = im.image_id
            rows.append((iid, iid not in self.excluded, iid in self.flips,
                         f"{rms[iid]:.4g}" if iid in rms else None,
                         cal is not None and cal.info.get("reference") == iid,
                         cal is None or iid in cal.image_ids))
        return rows

    # --- actions ---------------------------------------------------------------------------
    def exclude(self, grid: str):
        self.excluded.add(grid)
        self._save_settings()
        return self.run()

    def use_all(self):
        if not self.excluded:
            return None
        self.excluded.clear()
        self.reference = None
        self._save_settings()
        return self.run()

    def make_reference(self, grid: str):
        self.reference = grid
        self.excluded.discard(grid)
        self._save_settings()
        return self.run()

    def toggle_flip(self, grid: str):
        self.flips ^= {grid}
        self._save_settings()
        return self.run()

    def set_mirror(self, on: bool):
        self.mirror = bool(on)
        self._save_settings()
        return self.run() if self.calibration() is not None else None

    def run(self):
        """Calibrate the chosen generic model in the background; None while a job runs."""
        if self.job is not None:
            return None
        ms = self.ctx.state.matches
        kind = self.model_name.split("-", 1)[1]
        exclude = tuple(sorted(self.excluded))
        flips = tuple(sorted(f for f in self.flips if f in ms.images))
        mirror = self.mirror
        reference = self.reference if self.reference not in self.excluded else None
        self._save_settings()
        self._revision = self.ctx.state.revision

        def work(progress, cancel):
            return calibrate_generic(ms, kind, image_size=ms.image_size, exclude=exclude,
                                     reference=reference, flips=flips, mirror=mirror,
                                     progress=progress, cancel=cancel)

        return self.control.start(f"Calibrating {self.model_name}", work)

    def _calibrated(self, cal) -> None:
        self.step_index = -1
        self.ctx.state.set_calibration(self.model_name, cal, self._revision)
        self.ctx.info(f"{self.model_name}: RMS {cal.rms_px():.3f} px over {len(cal.image_ids)} grids")

    def badge(self) -> str:
        cal = self.calibration()
        return f"RMS {cal.rms_px():.2f} px" if cal is not None else "not calibrated"


def diagnostics(cal, model_name: str, reference: str | None) -> dict:
    """What the right column shows of ``cal.info``: overlap matrix and its ids, the
    suggested and used reference, the spectrum, nullity and verdict sentence."""
    info = dict(cal.info) if cal is not None else {}
    ids = [str(x) for x in info.get("overlap_ids", cal.image_ids if cal else [])]
    kind = model_name.split("-", 1)[1]
    sv = info.get(f"{kind}_singular_values", info.get("singular_values"))  # the requested system
    nullity = info.get(f"{kind}_nullity", info.get("nullity"))
    ov = info.get("overlap")
    return {"overlap": None if ov is None else np.asarray(ov, float), "ids": ids,
            "suggested": info.get("suggested_reference"), "reference": info.get("reference"),
            "chosen": reference, "sv": None if sv is None else np.asarray(sv, float),
            "nullity": int(nullity or 0), "verdict": _verdict(cal, info, kind, sv, nullity),
            "warnings": list(cal.warnings) if cal is not None else []}


def _verdict(cal, info: dict, kind: str, sv, nullity) -> str:
    if cal is None:
        return ""
    if sv is None:
        return (f"no linear-system spectrum: {info.get('init_method', 'start')}"
                f"<br>{info.get('pipeline', '')}" if "pushbroom" in info else
                "the core recorded no linear-system spectrum for this model")
    verdict = info.get("verdict")
    if verdict:
        look = {"near-central": "central (or nearly central)"}.get(
            verdict, verdict.replace("noncentral", "non-central"))
        return (f"{kind} linear system, nullity {nullity}: data <b>look {look}</b>"
                f"<br>{info.get('pipeline', '')}")
    return (f"central linear system ({info.get('init_method', 'linear')}), nullity "
            f"{nullity}. Run the axial or non-central model to test whether the "
            "data look non-central.")
