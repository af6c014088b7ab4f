"""The session state of the workbench: the one place where the data changes.

:class:`SessionState` holds what a :class:`core.io.session.Session` holds (the match
set, the calibrations, the chosen model, settings) plus the file it came from, the
undo stack of match edits and the "unsaved changes" flag. Views never change the
data directly: they call presenters, which call the methods here, which emit the
signals every step page listens to.

Calibrations are kept as ``core`` objects (``Calibration``) in memory and converted
with ``to_dict`` / ``from_dict`` only when the session is written or read.
"""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoStack

from core.calib import Calibration, CalibrationError
from core.calib.compare import Comparison
from core.io.session import Session, SessionError, load_session, save_session
from core.matches import MatchSet
from core.models import ModelError


def _one_line(e: Exception) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def comparison_from_dict(d: dict, calibrations: dict) -> Comparison:
    """Rebuild a ``Comparison`` from its ``to_dict()`` and the session's calibrations
    (name → Calibration); rows whose calibration is missing keep their figures only."""
    rows = list(d["models"])
    return Comparison(rows=rows, calibrations={r["model"]: calibrations[r["model"]]
                                               for r in rows if r["model"] in calibrations},
                      failed=dict(d.get("failed") or {}), recommended=d.get("recommended"),
                      reason=str(d.get("reason", "")),
                      ineligible=dict(d.get("ineligible") or {}))


class SessionState(QObject):
    """The open session.

    The model in use (``chosen``) is always explicit, never "whichever was computed
    last": the user's choice (:meth:`choose`) stays until the user chooses another;
    without one, a comparison makes its recommended model the one in use, and a single
    calibration computed while none is in use becomes it (``chosen_by`` says which:
    "user", "recommended" or "first").

    Signals: ``matches_changed(image_id)`` (``""`` = the whole set), ``calibrations_changed``,
    ``chosen_changed(name)``, ``dirty_changed(bool)``, ``path_changed(str)``,
    ``reset`` (a different session was loaded: every page redraws).
    """

    matches_changed = Signal(str)
    calibrations_changed = Signal()
    chosen_changed = Signal(str)
    dirty_changed = Signal(bool)
    path_changed = Signal(str)
    reset = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        self.undo_stack = QUndoStack(self)
        self.undo_stack.cleanChanged.connect(lambda _clean: self._emit_dirty())
        self.matches = MatchSet()
        self.image_paths: list[str] = []  # images loaded, detected or not
        self.calibrations: dict = {}  # name -> Calibration (core object)
        self.comparison = None  # core ComparisonReport or None
        self.chosen: str | None = None
        self.chosen_by: str | None = None  # "user", "recommended", "first" (see the class)
        self.settings: dict = {}
        self.path: str | None = None
        self.title = "untitled"
        self._other_dirty = False
        self._was_dirty = False
        self.revision = 0  # counts match-set changes (edits, detections)
        self.calibrated_at: dict[str, int] = {}  # name -> revision it was computed on

    # --- dirty tracking --------------------------------------------------------------
    @property
    def dirty(self) -> bool:
        return self._other_dirty or not self.undo_stack.isClean()

    def mark_dirty(self) -> None:
        self._other_dirty = True
        self._emit_dirty()

    def _mark_clean(self) -> None:
        self._other_dirty = False
        self.undo_stack.setClean()
        self._emit_dirty()

    def _emit_dirty(self) -> None:
        d = self.dirty
        if d != self._was_dirty:
            self._was_dirty = d
            self.dirty_changed.emit(d)

    # --- whole-session operations --------------------------------------------------------
    def new(self, title: str = "untitled") -> None:
        self.undo_stack.clear()
        self.matches, self.image_paths = MatchSet(), []
        self.calibrations, self.comparison, self.chosen = {}, None, None
        self.chosen_by = None
        self.settings, self.path, self.title = {}, None, title
        self.calibrated_at = {}
        self._mark_clean()
        self.path_changed.emit("")
        self.reset.emit()

    def to_session(self) -> Session:
        settings = dict(self.settings)
        settings["image_paths"] = list(self.image_paths)
        if self.chosen:
            settings["chosen_by"] = self.chosen_by or "user"
        cal = {name: c.to_dict() for name, c in self.calibrations.items()}
        if self.comparison is not None and hasattr(self.comparison, "to_dict"):
            settings["comparison"] = self.comparison.to_dict()
        return Session(matches=self.matches, calibrations=cal, chosen=self.chosen,
                       settings=settings)

    def load(self, path) -> list[str]:
        """Replace the state by the session at ``path`` (SessionError if refused).

        Returns one-line notes for the parts that could not be restored (a calibration
        written by a model this build does not know, say); the rest loads.
        """
        s = load_session(path)
        notes: list[str] = []
        calibrations = {}
        for name, d in (s.calibrations or {}).items():
            try:
                calibrations[name] = Calibration.from_dict(d)
            except (CalibrationError, ModelError, KeyError, TypeError, ValueError,
                    AttributeError, IndexError) as e:  # a damaged or foreign description
                notes.append(f"calibration {name} not restored: {_one_line(e)}")
        settings = dict(s.settings or {})
        comparison = None
        if "comparison" in settings:
            try:
                comparison = comparison_from_dict(settings["comparison"], calibrations)
            except (KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
                notes.append(f"model comparison not restored: {_one_line(e)}")
        self.undo_stack.clear()
        self.matches = s.matches
        paths = settings.pop("image_paths", None)
        self.image_paths = list(paths) if paths else [
            im.path for im in s.matches.images.values() if im.path]
        self.calibrations = calibrations
        self.calibrated_at = {}
        self.comparison = comparison
        chosen_by = settings.pop("chosen_by", "user")
        self.chosen = s.chosen if s.chosen in calibrations else None
        self.chosen_by = (chosen_by if chosen_by in ("user", "recommended", "first") else "user"
                          ) if self.chosen else None
        rec = comparison.recommended if comparison is not None else None
        if self.chosen is None and rec in calibrations:
            self.chosen, self.chosen_by = rec, "recommended"
        self.settings = settings
        self.path = str(Path(path))
        self.title = Path(path).stem
        self._mark_clean()
        self.path_changed.emit(self.path)
        self.reset.emit()
        return notes

    def save(self, path=None) -> Path:
        """Write the session atomically (to ``path`` or the current one)."""
        target = path or self.path
        if not target:
            raise SessionError("the session has no file yet: use Save As")
        folder = save_session(target, self.to_session())
        self.path, self.title = str(folder), folder.stem
        self._mark_clean()
        self.path_changed.emit(self.path)
        return folder

    def write_copy(self, path) -> Path:
        """Write the session to ``path`` without changing its file or its dirty flag (autosave)."""
        return save_session(path, self.to_session())

    # --- data changes (called by presenters) -----------------------------------------------
    def set_images(self, paths: list[str]) -> None:
        self.image_paths = list(dict.fromkeys(str(p) for p in paths))
        self.mark_dirty()
        self.matches_changed.emit("")

    def set_matches(self, ms: MatchSet) -> None:
        """A new detection result: edits of the old set can no longer be undone."""
        self.undo_stack.clear()
        self.matches = ms
        self.revision += 1
        self.calibrations, self.comparison, self.chosen = {}, None, None
        self.chosen_by = None
        self.calibrated_at = {}
        self.mark_dirty()
        self.matches_changed.emit("")
        self.calibrations_changed.emit()
        self.chosen_changed.emit("")

    def notify_matches(self, image_id: str) -> None:
        self.revision += 1
        self.matches_changed.emit(image_id)

    def is_stale(self, name: str) -> bool:
        """The matches changed since calibration ``name`` was computed."""
        return name in self.calibrations and self.calibrated_at.get(name, self.revision) != self.revision

    def set_calibration(self, name: str, calibration, revision: int | None = None) -> None:
        """Store a calibration; it becomes the model in use only when none is."""
        self.calibrations[name] = calibration
        self.calibrated_at[name] = self.revision if revision is None else revision
        self.mark_dirty()
        self.calibrations_changed.emit()
        if self.chosen not in self.calibrations:
            self._set_chosen(name, "first")

    def set_comparison(self, report, calibrations: dict, revision: int | None = None) -> None:
        """Store a comparison and its calibrations; its recommended model becomes the one
        in use unless the user chose another that is still calibrated."""
        self.comparison = report
        self.calibrations.update(calibrations)
        for name in calibrations:
            self.calibrated_at[name] = self.revision if revision is None else revision
        self.mark_dirty()
        self.calibrations_changed.emit()
        rec = getattr(report, "recommended", None)
        user_keeps = self.chosen_by == "user" and self.chosen in self.calibrations
        if rec in self.calibrations and not user_keeps:
            self._set_chosen(rec, "recommended")
        elif self.chosen not in self.calibrations:
            self._set_chosen(None, None)

    def choose(self, name: str | None) -> None:
        """The user's choice of the model in use (None: none)."""
        if name is not None and name not in self.calibrations:
            raise ValueError(f"no calibration named {name!r}")
        self._set_chosen(name, "user" if name else None)

    def _set_chosen(self, name: str | None, by: str | None) -> None:
        changed = name != self.chosen
        self.chosen, self.chosen_by = name, by
        if changed:
            self.mark_dirty()
            self.chosen_changed.emit(name or "")

    def chosen_calibration(self):
        """(name, Calibration) of the model in use (``chosen``), (None, None) when none is."""
        if self.chosen and self.chosen in self.calibrations:
            return self.chosen, self.calibrations[self.chosen]
        return None, None

    def set_setting(self, key: str, value, dirty: bool = True) -> None:
        if self.settings.get(key) != value:
            self.settings[key] = value
            if dirty:
                self.mark_dirty()
