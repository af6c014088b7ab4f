"""The state and the work of the "Structure from motion" step, without a widget.

    p = SfmPresenter(ctx)                  # app.steps.base.Context
    p.load_demo()                          # a simulated room corner: pinhole + fisheye
    p.set_images(paths)                    # or images, each with the session's model in use
    p.load_camera(1, "other.raycal")       # a model JSON/YAML or another session, per image
    p.match()                              # background: SIFT + epipolar filter, every pair
    p.add_match(ua, va, ub, vb)            # undoable edits of the shown pair (undo_stack)
    p.reconstruct()                        # background: motion, triangulation, BA
    p.set_subset("A", point_rows); p.measure()      # planarity / orthogonality
    p.export_points("points.ply"); p.export_poses("poses.json")

Views are (image, camera model, where the model came from); matches are one
:class:`core.sfm.match_edits.PairMatches` per pair of views (i < j); the editor shows the
pair :attr:`pair`. Every change of the matches is an undoable edit on :attr:`undo_stack`
(the whole pair's matches before and after: small arrays). Signals: ``changed`` (views,
matches or result: redraw), ``matches_changed`` (the shown pair's matches only),
``result_changed``, ``measured(text)``; the jobs' ``busy_changed`` / ``progress`` /
``finished`` / ``failed`` / ``cancelled`` are those of :attr:`control`. Failures reach
the user through ``ctx.error`` as one line.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from app.job_control import JobControl
from app.steps.sfm import figures
from core.errors import RaycalError
from core.sfm import match_edits as edits
from core.sfm.match_edits import PairMatches

BA_CHOICES = ("ray-point", "reprojection", "both", "none")
FRUSTUM_DEPTH = 0.08    # cameras drawn this fraction of the scene size deep


@dataclass
class View:
    """One image of the reconstruction: grey image (H, W) uint8, its camera model (or None),
    the image's name, where the model came from, and its file (None: not from a file)."""

    image: np.ndarray
    model: object
    name: str
    source: str
    path: str | None = None


class MatchesEdit(QUndoCommand):
    """One edit of the matches: every pair's PairMatches before and after (small arrays)."""

    def __init__(self, presenter: "SfmPresenter", text: str, before: dict, after: dict, pair):
        super().__init__(text)
        self.presenter, self.before, self.after, self.pair = presenter, before, after, pair

    def redo(self) -> None:
        self.presenter._set_pairs(self.after, self.pair)

    def undo(self) -> None:
        self.presenter._set_pairs(self.before, self.pair)


class SfmPresenter(QObject):
    changed = Signal()
    matches_changed = Signal()
    result_changed = Signal()
    measured = Signal(str)

    def __init__(self, ctx, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        self.views: list[View] = []
        self.pairs: dict[tuple[int, int], PairMatches] = {}
        self.pair = (0, 1)
        self.ba = "ray-point"
        self.threshold_px = 2.0
        self.result = None            # (Reconstruction, Tracks) of the last run
        self.stale = False            # the matches changed since the result
        self.subsets: dict[str, np.ndarray] = {}
        self.undo_stack = QUndoStack(self)
        self.control = JobControl(ctx.runner, self)
        self.control.failed.connect(lambda m: ctx.error(f"structure from motion: {m}"))
        self.control.finished.connect(lambda out: self._on_done(out))
        self._on_done = lambda out: None
        ctx.state.reset.connect(self._session_changed)

    # --- views ----------------------------------------------------------------------------
    def load_demo(self) -> None:
        """The simulated pair of :mod:`app.steps.sfm.demo` with its true camera models,
        rendered in the background."""
        if self.control.busy():
            return
        from app.steps.sfm.demo import demo_views

        def work(progress, cancel):
            progress(0, 1, "rendering the simulated pair")
            return [View(img, model, f"simulated {name}", f"simulator: {name} (true model)")
                    for (img, model, _R, _t), name in zip(demo_views(), ("pinhole", "fisheye"))]
        self._on_done = self.set_views
        self.control.start("Rendering the simulated pair", work)

    def set_images(self, paths) -> None:
        """Images from files, each with the session's model in use (if any); RaycalError
        (one line) when an image cannot be read."""
        import cv2
        name, cal = self.ctx.state.chosen_calibration()
        views = []
        for p in paths:
            img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise RaycalError(f"image {p} cannot be read")
            model = cal.model if cal is not None else None
            views.append(View(img, model, Path(p).name, f"session: {name}" if cal else "no camera",
                              str(Path(p).absolute())))
        self.set_views(views)

    def set_views(self, views: list[View]) -> None:
        """Start over with ``views`` (images with their cameras): no matches, no result."""
        self._start_over(views)
        self.ctx.state.mark_dirty()

    def _start_over(self, views: list[View], pairs=None, pair=(0, 1)) -> None:
        self.views, self.pairs, self.pair = list(views), dict(pairs or {}), pair
        self.undo_stack.clear()
        self._drop_result()
        self.changed.emit()

    def load_camera(self, index: int, path) -> None:
        """View ``index``'s camera from a model file or a session (its model in use);
        RaycalError (one line) when it cannot be read or does not fit the image."""
        from app.steps.sfm.work import load_camera
        model, source = load_camera(path)
        self.set_camera(index, model, source)

    def use_session_camera(self, index: int) -> None:
        name, cal = self.ctx.state.chosen_calibration()
        if cal is None:
            raise RaycalError("this session has no model in use: calibrate first, or load a model file")
        self.set_camera(index, cal.model, f"session: {name}")

    def set_camera(self, index: int, model, source: str) -> None:
        view = self.views[index]
        h, w = view.image.shape[:2]
        if tuple(model.image_size) != (w, h):
            raise RaycalError(f"the camera is {model.image_size[0]}×{model.image_size[1]} px but "
                              f"{view.name} is {w}×{h}")
        view.model, view.source = model, source
        self._drop_result()
        self.ctx.state.mark_dirty()
        self.changed.emit()

    def ready(self) -> str:
        """'' when matching can run, else what is missing (one sentence)."""
        if len(self.views) < 2:
            return "Choose two or more images of calibrated cameras, or load the simulated demo."
        missing = [v.name for v in self.views if v.model is None]
        return f"No camera for {', '.join(missing)}: load a model or a session." if missing else ""

    # --- the shown pair and its edits --------------------------------------------------------
    def set_pair(self, a: int, b: int) -> None:
        if a == b or not (0 <= a < len(self.views) and 0 <= b < len(self.views)):
            return
        self.pair = (min(a, b), max(a, b))
        self.changed.emit()

    def matches(self) -> PairMatches:
        """The shown pair's matches (empty when none yet)."""
        empty = PairMatches.from_pixels(self.pair, np.zeros((0, 2)), np.zeros((0, 2)))
        return self.pairs.get(self.pair, empty)

    def _edit(self, text: str, after: PairMatches) -> None:
        self.undo_stack.push(MatchesEdit(self, text, dict(self.pairs),
                                         {**self.pairs, after.views: after}, after.views))

    def _set_pairs(self, pairs: dict, pair=None) -> None:
        """Every pair's matches; ``pair``: an edit of that pair only (shown, the rest kept)."""
        self.pairs = dict(pairs)
        self.stale = self.result is not None
        self.ctx.state.mark_dirty()
        if pair is not None and pair != self.pair:
            self.pair = pair
            self.changed.emit()
        elif pair is not None:
            self.matches_changed.emit()
        else:
            self.changed.emit()

    def set_pair_matches(self, m: PairMatches, text: str = "Set matches") -> None:
        """Replace the matches of the pair ``m.views`` (an undoable edit) and show that pair."""
        a, b = m.views
        if not (0 <= a < b < len(self.views)):
            raise RaycalError(f"matches of views {a} and {b}: the views are 0 to {len(self.views) - 1}, "
                              "the first one lower")
        self._edit(text, m)

    def add_match(self, ua: float, va: float, ub: float, vb: float) -> None:
        self._edit("Add match", edits.add_match(self.matches(), (ua, va), (ub, vb)))

    def move_match(self, index: int, side: int, u: float, v: float) -> None:
        self._edit(f"Move match {index}", edits.move_match(self.matches(), index, side, (u, v)))

    def delete_matches(self, indices) -> None:
        if len(indices):
            self._edit(f"Delete {len(indices)} matches", edits.delete_matches(self.matches(), indices))

    def set_outliers(self, indices, outlier: bool) -> None:
        status = edits.OUTLIER if outlier else edits.MANUAL
        self._edit("Reject matches" if outlier else "Accept matches",
                   edits.set_status(self.matches(), indices, status))

    # --- jobs ------------------------------------------------------------------------------
    def match(self) -> None:
        """Match every pair of views in the background (replaces the matches: one undoable edit)."""
        if self.ready() or self.control.busy():
            return
        from core.sfm.matching import match_all
        images, models = [v.image for v in self.views], [v.model for v in self.views]
        th = self.threshold_px

        def work(progress, cancel):
            return match_all(images, models, 0.75, th, 0, progress=progress, cancel=cancel)
        self._on_done = self._matched
        self.control.start("Matching images", work)

    def _matched(self, pairs) -> None:
        self.undo_stack.push(MatchesEdit(self, "Match images", dict(self.pairs),
                                         {m.views: m for m in pairs}, None))

    def tracks(self):
        from core.sfm.matching import tracks_from_pairs
        from core.sfm.reconstruct import Tracks
        return Tracks(*tracks_from_pairs(list(self.pairs.values())))

    def reconstruct(self) -> None:
        """Motion, triangulation and bundle adjustment of the used matches, in the background."""
        if self.ready() or self.control.busy():
            return
        if not self.pairs:
            self.ctx.error("structure from motion: no matches yet; press Match or add matches")
            return
        from core.sfm.reconstruct import reconstruct
        models, tracks, ba = [v.model for v in self.views], self.tracks(), self.ba

        def work(progress, cancel):
            return reconstruct(models, tracks, ba=ba, progress=progress, cancel=cancel), tracks
        self._on_done = self._reconstructed
        self.control.start("Reconstructing", work)

    def _reconstructed(self, out) -> None:
        self.result, self.stale, self.subsets = out, False, {}
        self.changed.emit()

    def _drop_result(self) -> None:
        self.result, self.stale, self.subsets = None, False, {}

    def _session_changed(self) -> None:
        if self.control.busy():
            self.control.cancel()
        self._start_over([])

    # --- the saved step ---------------------------------------------------------------------
    def gui_state(self, subsets: dict) -> dict:
        """The views, cameras, matches, options and the last reconstruction as a GUI-state
        dict (:mod:`.saved`);
        subsets: name → the subset's text; {} without views."""
        from app.steps.sfm.saved import step_dict
        if not self.views:
            return {}
        return step_dict(self.views, self.pairs, self.pair, self.ba, self.threshold_px, subsets,
                         self.result, self.stale)

    def restore_gui_state(self, d: dict) -> dict:
        """Bring back a step saved by :meth:`gui_state`, its reconstruction shown again (not
        dirty, nothing to undo); returns its subset texts. A malformed entry is refused
        whole, the reason through ctx.error."""
        from app.steps.sfm.saved import read_step
        saved, why = read_step(d, BA_CHOICES)
        if saved is None:
            self.ctx.error(f"structure from motion: the saved step is not restored ({why})")
            return {}
        self.ba, self.threshold_px = saved.ba, saved.threshold_px
        self._start_over([View(*v) for v in saved.views], saved.pairs, saved.pair)
        if saved.result is not None:
            self.result, self.stale = saved.result, saved.stale
            self.changed.emit()
        return saved.subsets

    # --- results ------------------------------------------------------------------------------
    def report(self) -> dict:
        """The reconstruction's report (core.sfm.reconstruct.Reconstruction.report), {} without."""
        return {} if self.result is None else self.result[0].report()

    def rms_px(self) -> float | None:
        """Re-projection RMS (px) of the final points over the used observations, or None."""
        if self.result is None:
            return None
        return figures.reprojection_rms(self.result[0], [v.model for v in self.views], self.result[1])

    def histories(self) -> dict[str, np.ndarray]:
        """BA name → cost per iteration (½Σ‖r‖², start and each accepted step)."""
        if self.result is None:
            return {}
        return {k: np.asarray(b.history, float) for k, b in self.result[0].bundles.items()}

    def scene_data(self) -> dict:
        """What the 3D view draws (``app.steps.sfm.scene3d.Recon3D``'s fields): points (P, 3),
        frusta, labels, positions (V, 3), rays (starts, ends, error px), subsets; world frame."""
        rec, tracks = self.result
        models = [v.model for v in self.views]
        points = rec.points[np.isfinite(rec.points).all(1)]
        from core.sfm.evaluate import scene_size
        depth = FRUSTUM_DEPTH * (scene_size(points) if len(points) >= 2 else 1.0)
        return {"points": points, "frusta": figures.view_frusta(rec, models, depth),
                "labels": [f"{k}: {v.name}" for k, v in enumerate(self.views)],
                "positions": figures.view_positions(rec, models, tracks),
                "rays": figures.observation_rays(rec, models, tracks),
                "subsets": {k: rec.points[rows] for k, rows in self.subsets.items()}}

    def point_rows_of_matches(self, indices) -> np.ndarray:
        """Rows in the result's points of the shown pair's matches ``indices`` (those
        reconstructed), sorted."""
        if self.result is None:
            return np.zeros(0, int)
        rec, tracks = self.result
        m = self.matches()
        a = self.pair[0]
        key = {(int(v), round(float(p[0]), 3), round(float(p[1]), 3)): int(i)
               for v, p, i in zip(tracks.view, tracks.pixel, tracks.point)}
        ids = [key.get((a, round(float(m.pixels_a[i][0]), 3), round(float(m.pixels_a[i][1]), 3)))
               for i in indices if 0 <= i < len(m)]
        rows = np.searchsorted(rec.point_ids, [i for i in ids if i is not None])
        rows = rows[(rows < len(rec.point_ids))]
        return np.unique(rows[np.isfinite(rec.points[rows]).all(1)]) if len(rows) else rows

    def measure_text_subsets(self, text_a: str, text_b: str) -> None:
        """Planarity (``core.sfm.evaluate``, % of the whole reconstruction's size) of subsets A
        and B (rows of the reconstructed points, "0-20, 25") and the deviation from 90° of the
        angle between their planes; ``measured(text)``. RaycalError (one line) for a bad
        list or a subset that has no plane."""
        from core.sfm import evaluate
        if self.result is None:
            raise RaycalError("reconstruct first: the subsets are rows of the reconstructed points")
        points = self.result[0].points
        size = evaluate.scene_size(points)
        subsets = {}
        for name, text in (("A", text_a), ("B", text_b)):
            if text.strip():
                try:
                    rows = figures.parse_rows(text, len(points))
                except ValueError as e:
                    raise RaycalError(f"subset {name}: {e}") from None
                subsets[name] = rows[np.isfinite(points[rows]).all(1)]
        if not subsets:
            raise RaycalError("give subset A (and B): point numbers, or select matches and press A ←")
        lines = []
        for name, rows in subsets.items():
            try:
                flat = evaluate.planarity(points[rows], size)
            except RaycalError as e:
                raise RaycalError(f"subset {name}: {e}") from None
            lines.append(f"{name}: {len(rows)} points, planarity {flat:.3f} % of the scene size")
        if len(subsets) == 2:
            a, b = subsets["A"], subsets["B"]
            err = evaluate.orthogonality(np.vstack([points[a], points[b]]),
                                         np.r_[np.zeros(len(a), int), np.ones(len(b), int)], [(0, 1)])
            lines.append(f"planes A and B: orthogonality error {err:.2f}° (|angle − 90°|)")
        self.subsets = subsets
        self.measured.emit("\n".join(lines))
        self.result_changed.emit()

    def export_points(self, path) -> None:
        """Write the reconstructed points as ASCII PLY (atomic); RaycalError / WriteError."""
        from core.io.ply import write_ply
        rec = self.result[0]
        write_ply(path, rec.points[np.isfinite(rec.points).all(1)])

    def export_poses(self, path) -> None:
        """Write the views' poses as JSON (atomic), as ``raycal sfm``'s poses.json;
        ``core.io.atomic.WriteError`` when it cannot be written."""
        import json

        from app.steps.sfm.work import poses_dict
        from core.io.atomic import atomic_write_text
        d = poses_dict(self.result[0], [v.model for v in self.views])
        atomic_write_text(path, json.dumps(d, indent=2) + "\n")

