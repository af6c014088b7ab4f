"""The state and the work of the "Mixed cameras" step, without a widget.

    p = MixedPresenter(state, runner)          # app.state.SessionState, app.jobs.JobRunner
    p.open_demo()                              # the bundled para + perspective pair
    p.result_ready.connect(show)               # the PairEstimate, on the UI thread
    p.estimate_f()                             # LO-RANSAC in the job runner's pool

It holds the two images and their camera kinds, the correspondences (pairs (N, 4) px
``u1,v1,u2,v2``, planes (N,) int, −1: none) with a status and an epipolar distance per
pair, the last estimate of F and what it calibrated. Every change of the pairs is an
undoable edit on :attr:`undo_stack`. Long work (board detection, SIFT matching, the
estimate of F) runs through the job runner; the results, the messages and what the
view should redraw are announced by the signals below.
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

import resources
from app.job_control import JobControl
from app.steps.mixed import calibration, texts
from app.steps.mixed.saved import VERSION as SAVED_VERSION
from app.steps.mixed.saved import estimate_dict, saved_pair
from app.steps.mixed.texts import INLIER, KIND_LABEL, OUTLIER, UNKNOWN
from core import epipolar as ep
from core.epipolar.matching import detect_board_pairs, match_sift
from core.epipolar.pairfile import PairFileError, read_pairs, write_pairs

DEMO_PAIR = resources.path("demo", "mixed")


class PairsEdit(QUndoCommand):
    """One edit of the correspondences: the whole table before and after (small arrays)."""

    def __init__(self, presenter: "MixedPresenter", text: str, before: tuple, after: tuple):
        super().__init__(text)
        self.presenter, self.before, self.after = presenter, before, after

    def redo(self) -> None:
        self.presenter._apply(self.after)

    def undo(self) -> None:
        self.presenter._apply(self.before)


class MixedPresenter(QObject):
    """The mixed-camera pair and its epipolar geometry. Signals:

    ``changed``: the pairs, their status, the estimate or the kinds changed (redraw all);
    ``images_changed(side)``: image ``side`` (1 or 2) was loaded;
    ``overlay_changed``: the query point, the pending click or the recovered para changed;
    ``picked(text)``: a line on the last click or selection;
    ``calibrated(text, refused)``: a calibration result or refusal (rich text);
    ``inputs_suggested(values)``: start values of inputs, keys among ``centre`` (x0, y0),
    ``para`` (r, x0, y0), ``principal`` (cx, cy) px and ``targets`` (list of board specs);
    ``busy_changed(bool)``, ``progress(done, total, message)``: the running job;
    ``result_ready(estimate)``: a new ``core.epipolar.PairEstimate``;
    ``cleared``: a different session, nothing loaded; ``info(text)``, ``failed(text)``.
    """

    changed = Signal()
    images_changed = Signal(int)
    overlay_changed = Signal()
    picked = Signal(str)
    calibrated = Signal(str, bool)
    inputs_suggested = Signal(dict)
    busy_changed = Signal(bool)
    progress = Signal(int, int, str)
    result_ready = Signal(object)
    cleared = Signal()
    info = Signal(str)
    failed = Signal(str)

    def __init__(self, state, runner, parent=None):
        super().__init__(parent)
        self.state, self.runner = state, runner
        self.kinds: tuple[str, str] = ("persp", "persp")
        self.ransac, self.threshold = True, 1.5
        self.undo_stack = QUndoStack(self)
        self.control = JobControl(runner, self)
        self.control.busy_changed.connect(self.busy_changed)
        self.control.progress.connect(self.progress)
        self.control.finished.connect(lambda result: self._on_done(result))
        self.control.failed.connect(self.failed)
        self.control.cancelled.connect(lambda: self.info.emit(f"{self._job_name}: cancelled"))
        self._on_done, self._job_name = (lambda result: None), ""
        self._forget()
        state.reset.connect(self.reset)

    def _forget(self) -> None:
        """No images, no pairs, no estimate (the kinds and the options stay)."""
        self.paths: list[str | None] = [None, None]
        self.images: list[np.ndarray | None] = [None, None]
        self.truth: dict | None = None    # ground truth of the demo pair
        self.pairs = np.zeros((0, 4))
        self.planes = np.zeros(0, int)
        self._clear_estimate()
        self.query = None                 # (side, u, v) of the last click in Explore mode
        self.pending = None               # (side, u, v): first click of a pair being added
        self.f_hint = "No F yet."
        self.calibration_text = ("", False)

    def _clear_estimate(self) -> None:
        self.status = np.zeros(len(self.pairs), np.int8)
        self.resid = np.full(len(self.pairs), np.nan)
        self.estimate = None              # core.epipolar.PairEstimate of the current kinds
        self.stale = False                # the pairs changed since the estimate
        self.para: ep.ParaIntrinsics | None = None  # last recovered para intrinsics

    # --- kinds and options ---------------------------------------------------------------
    def set_kinds(self, k1: str, k2: str) -> None:
        """Choose the camera kinds of image 1 and image 2 (keys of ``texts.KIND_LABEL``);
        a change drops the estimate."""
        for k in (k1, k2):
            if k not in KIND_LABEL:
                raise ValueError(f"unknown camera kind {k!r}")
        if (k1, k2) == self.kinds:
            return
        self.kinds = (k1, k2)
        self._clear_estimate()
        self.f_hint = "No F yet."
        self.changed.emit()

    def set_options(self, ransac: bool, threshold: float) -> None:
        """Estimate F with LO-RANSAC (inlier threshold px) or linearly from every pair."""
        self.ransac, self.threshold = bool(ransac), float(threshold)

    def pair_spec(self):
        """The catalogue entry of the chosen kinds; raises NoBilinearForm with the reason."""
        return ep.pair_spec(*self.kinds)

    def spec_line(self) -> tuple[str, bool]:
        """(the catalogue entry of the kinds or the refusal, whether F can be estimated)."""
        try:
            return texts.spec_line(self.pair_spec()), True
        except ep.EpipolarError as e:
            return str(e), False

    def para_side(self) -> int | None:
        k1, k2 = self.kinds
        return 1 if k1 == "para" else 2 if k2 == "para" else None

    def image_size(self, side: int) -> tuple[int, int] | None:
        """(width, height) px of image ``side``, None when it has none."""
        img = self.images[side - 1]
        return None if img is None else (int(img.shape[1]), int(img.shape[0]))

    def title(self, side: int) -> str:
        p, size = self.paths[side - 1], self.image_size(side)
        dims = f" · {size[0]}×{size[1]}" if size else ""
        return (f"Image {side}: {Path(p).name if p else 'no image'}{dims} · "
                f"{KIND_LABEL[self.kinds[side - 1]]}")

    def f_text(self) -> str:
        return texts.f_summary(self.estimate.summary()) if self.estimate else self.f_hint

    def count_line(self) -> str:
        return texts.count_line(len(self.pairs), int((self.status == OUTLIER).sum()),
                                len(self.plane_counts()), self.stale)

    def plane_counts(self) -> list[tuple[int, int]]:
        """(plane label, number of pairs) of each plane, in label order."""
        labels, counts = np.unique(self.planes[self.planes >= 0], return_counts=True)
        return [(int(p), int(n)) for p, n in zip(labels, counts)]

    def badge(self) -> str:
        if self.estimate is not None:
            s = self.estimate.summary()
            return f"F {s['shape'][0]}×{s['shape'][1]} · RMS {s['rms_px']:.2f} px"
        return f"{len(self.pairs)} pairs" if len(self.pairs) else "no pair yet"

    # --- edits -----------------------------------------------------------------------------
    def _snapshot(self) -> tuple:
        return (self.pairs.copy(), self.planes.copy(), self.status.copy(), self.resid.copy())

    def _apply(self, snap: tuple) -> None:
        self.pairs, self.planes, self.status, self.resid = (a.copy() for a in snap)
        self.stale = self.estimate is not None
        self.set_pending(None)
        self.state.mark_dirty()
        self.changed.emit()

    def _edit(self, text: str, pairs, planes, status, resid) -> None:
        self.undo_stack.push(PairsEdit(self, text, self._snapshot(),
                                       (np.asarray(pairs, float).reshape(-1, 4),
                                        np.asarray(planes, int).reshape(-1),
                                        np.asarray(status, np.int8).reshape(-1),
                                        np.asarray(resid, float).reshape(-1))))

    def set_pairs(self, pairs, planes=None, text: str = "Set correspondences") -> None:
        """Replace every correspondence (an undoable edit): pairs (N, 4), planes (N,) or None."""
        pairs = np.asarray(pairs, float).reshape(-1, 4)
        planes = np.full(len(pairs), -1) if planes is None else np.asarray(planes, int)
        self._edit(text, pairs, planes, np.zeros(len(pairs), np.int8), np.full(len(pairs), np.nan))

    def add_pair(self, u1: float, v1: float, u2: float, v2: float, plane: int = -1) -> None:
        self._edit("Add pair", np.vstack([self.pairs, [[u1, v1, u2, v2]]]),
                   np.append(self.planes, plane), np.append(self.status, UNKNOWN),
                   np.append(self.resid, np.nan))

    def delete_pair(self, index: int | None) -> None:
        """Delete pair ``index`` (None or out of range: a note asking to select one)."""
        if index is None or not 0 <= index < len(self.pairs):
            self.info.emit("select a pair first (click one of its points)")
            return
        keep = np.arange(len(self.pairs)) != index
        self._edit("Delete pair", self.pairs[keep], self.planes[keep], self.status[keep],
                   self.resid[keep])

    def move_point(self, side: int, index: int, u: float, v: float) -> None:
        """Move the point of pair ``index`` in image ``side`` to (u, v) px."""
        if not 0 <= index < len(self.pairs):
            return
        pairs, status, resid = self.pairs.copy(), self.status.copy(), self.resid.copy()
        pairs[index, 2 * side - 2:2 * side] = (u, v)
        status[index], resid[index] = UNKNOWN, np.nan
        self._edit("Move point", pairs, self.planes, status, resid)

    # --- clicks ----------------------------------------------------------------------------
    def set_pending(self, pending) -> None:
        """The first click (side, u, v) of a pair being added, or None."""
        self.pending = pending
        self.overlay_changed.emit()

    def click_to_add(self, side: int, u: float, v: float) -> None:
        """Edit mode: a first click in one image, then its match in the other adds a pair."""
        if self.pending is None or self.pending[0] == side:
            self.set_pending((side, u, v))
            self.picked.emit(f"pair started in image {side} at ({u:.1f}, {v:.1f}): "
                             f"now click its match in image {3 - side}")
            return
        s0, u0, v0 = self.pending
        (a, b), (c, d) = ((u0, v0), (u, v)) if s0 == 1 else ((u, v), (u0, v0))
        self.add_pair(a, b, c, d)
        self.picked.emit(f"pair {len(self.pairs) - 1} added: ({a:.1f}, {b:.1f}) ↔ "
                         f"({c:.1f}, {d:.1f})")

    def show_curve(self, side: int, u: float, v: float) -> str | None:
        """Explore: the epipolar curve of (u, v) px in image ``side`` is to be drawn in the
        other image; returns its kind (line, circle, conic, line_pair), None without F."""
        if self.estimate is None:
            self.picked.emit("estimate F first: then a click draws its epipolar curve")
            return None
        self.query = (side, u, v)
        self.overlay_changed.emit()
        kind = ep.epipolar_curve(self.estimate.fundamental, (u, v), source=side).kind
        self.picked.emit(f"({u:.1f}, {v:.1f}) in image {side}: its epipolar "
                         f"{texts.CURVE_NAME[kind]} is drawn in image {3 - side}")
        return kind

    def select_pair(self, index: int) -> None:
        """Pair ``index`` (−1: none) was selected: its curves replace the query's."""
        self.query = None
        self.overlay_changed.emit()
        if 0 <= index < len(self.pairs):
            self.picked.emit(texts.pair_line(index, self.pairs[index], self.status[index],
                                             self.planes[index], self.resid[index]))

    def curves(self, selected: int | None) -> list[tuple[int, ep.EpipolarCurve]]:
        """(image it is drawn in, curve) of the query point, else of both points of pair
        ``selected``; empty without an estimate."""
        if self.estimate is None:
            return []
        if self.query is not None:
            wanted = [self.query]
        elif selected is not None and 0 <= selected < len(self.pairs):
            wanted = [(1, *self.pairs[selected, :2]), (2, *self.pairs[selected, 2:])]
        else:
            wanted = []
        out = []
        for side, u, v in wanted:
            other = 3 - side
            size = self.image_size(other)
            if size is not None:
                out.append((other, ep.epipolar_curve(self.estimate.fundamental, (u, v),
                                                     source=side, image_size=size)))
        return out

    def epipoles(self, side: int) -> np.ndarray:
        """(k, 2) px epipoles of image ``side`` of the estimate ((0, 2) without one)."""
        if self.estimate is None:
            return np.zeros((0, 2))
        return ep.epipoles(self.estimate.fundamental, side)

    def rim(self, side: int):
        """((x0, y0), radius) px of the mirror rim of image ``side`` when it is the para view
        of a pair with a known rim (the demo), else None."""
        rim = (self.truth or {}).get("para") or {}
        if side != self.para_side() or "rim_px" not in rim:
            return None
        return (rim["x0"], rim["y0"]), rim["rim_px"]

    # --- loading ---------------------------------------------------------------------------
    def load_image(self, side: int, path) -> bool:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            self.failed.emit(f"cannot read the image {path}")
            return False
        self.images[side - 1] = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        self.paths[side - 1] = str(path)
        self.truth = None
        self.images_changed.emit(side)
        return True

    def choose_image(self, side: int, path) -> bool:
        """Image ``side`` chosen by the user (a change to mark in the session)."""
        if self.load_image(side, path):
            self.state.mark_dirty()
            return True
        return False

    def load_images(self, paths) -> bool:
        """Image 1 and image 2 at once (a change to mark in the session)."""
        if len(paths) != 2:
            self.failed.emit(f"choose exactly two images, got {len(paths)}")
            return False
        if self.load_image(1, paths[0]) and self.load_image(2, paths[1]):
            self.state.mark_dirty()
            return True
        return False

    def open_demo(self) -> bool:
        """The bundled simulated para + perspective pair with its correspondences."""
        try:
            info = json.loads((DEMO_PAIR / "pair.json").read_text("utf-8"))
            pairs, planes = read_pairs(DEMO_PAIR / info["correspondences"])
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, PairFileError) as e:
            self.failed.emit(f"the demo pair is missing or damaged: {e}")
            return False
        self.set_kinds(*info["cameras"])
        for side in (1, 2):
            if not self.load_image(side, DEMO_PAIR / info["images"][side - 1]):
                return False
        self.undo_stack.clear()
        self.pairs, self.planes = pairs, planes
        self._clear_estimate()
        self.query, self.truth = None, info.get("truth")
        self.f_hint = "No F yet: press Estimate F."
        self._note_calibration("", False)
        specs = [info["planes"][k] for k in sorted(info.get("planes", {}), key=int)]
        self.inputs_suggested.emit(self._known_values() | ({"targets": specs} if specs else {}))
        self.changed.emit()
        self.info.emit(f"demo pair opened: {info.get('title', 'mixed pair')} — {len(pairs)} "
                       "correspondences; press Estimate F")
        return True

    def _known_values(self) -> dict:
        """Start values of the calibration inputs: the demo's truth or the image centres."""
        out = {}
        ps = self.para_side()
        sizes = [self.image_size(s) for s in (1, 2)]
        if ps is not None and sizes[ps - 1]:
            w, h = sizes[ps - 1]
            p = (self.truth or {}).get("para") or {"r": min(w, h) / 2, "x0": (w - 1) / 2,
                                                     "y0": (h - 1) / 2}
            out["centre"], out["para"] = (p["x0"], p["y0"]), (p["r"], p["x0"], p["y0"])
        other = 2 if ps == 1 else 1
        if sizes[other - 1]:
            w, h = sizes[other - 1]
            q = (self.truth or {}).get("persp") or {"cx": (w - 1) / 2, "cy": (h - 1) / 2}
            out["principal"] = (q["cx"], q["cy"])
        return out

    def import_pairs(self, path) -> bool:
        try:
            pairs, planes = read_pairs(path)
        except PairFileError as e:
            self.failed.emit(str(e))
            return False
        self.set_pairs(pairs, planes, "Import correspondences")
        self.info.emit(f"imported {len(pairs)} correspondences from {Path(path).name}")
        return True

    def export_pairs(self, path) -> bool:
        try:
            write_pairs(path, self.pairs, self.planes)
        except PairFileError as e:
            self.failed.emit(str(e))
            return False
        self.info.emit(f"saved {len(self.pairs)} correspondences to {path}")
        return True

    # --- background work ---------------------------------------------------------------------
    def busy(self) -> bool:
        return self.control.busy()

    def cancel(self) -> None:
        self.control.cancel()

    def _run(self, name: str, fn, on_done) -> bool:
        """Start ``fn(progress, cancel)`` through the step's :class:`JobControl`;
        ``on_done(result)`` on the UI thread. One job at a time."""
        if self.control.busy():
            self.info.emit("wait for the running job (or cancel it)")
            return False
        self._on_done, self._job_name = on_done, name
        self.control.start(name, fn)
        return True

    def _both_images(self) -> bool:
        if self.images[0] is None or self.images[1] is None:
            self.failed.emit("load both images first")
            return False
        return True

    def detect(self, specs) -> bool:
        """Find the boards (``core.targets`` specs, one plane each) in both images."""
        specs = [s.strip() for s in specs if s.strip()]
        if not self._both_images():
            return False
        if not specs:
            self.failed.emit("give the target spec of each board, e.g. chessboard:9x6:25mm")
            return False
        img1, img2 = self.images

        def done(found) -> None:
            self.set_pairs(found.pairs, found.planes, "Detect boards")
            self.info.emit(f"{len(found.pairs)} correspondences from the boards — "
                           + "; ".join(found.notes))

        return self._run("Detecting boards", lambda progress, cancel: detect_board_pairs(
            img1, img2, specs, progress, cancel), done)

    def match_sift(self) -> bool:
        """Match SIFT features between the two images (expect outliers)."""
        if not self._both_images():
            return False
        img1, img2 = self.images

        def done(pairs) -> None:
            self.set_pairs(pairs, None, "Match SIFT features")
            self.info.emit(f"{len(pairs)} SIFT matches (expect outliers between different "
                           "cameras: estimate F with RANSAC)")

        return self._run("Matching features", lambda progress, cancel: match_sift(
            img1, img2, progress=progress, cancel=cancel), done)

    def estimate_f(self) -> bool:
        """Estimate F of the kinds from the pairs in the background (result_ready)."""
        try:
            spec = self.pair_spec()
        except ep.EpipolarError as e:
            self.failed.emit(str(e))
            return False
        if len(self.pairs) < spec.min_n:
            self.failed.emit(f"{spec.name}: a {spec.shape[0]}×{spec.shape[1]} F needs at least "
                             f"{spec.min_n} correspondences, there are {len(self.pairs)}")
            return False
        px1, px2 = self.pairs[:, :2].copy(), self.pairs[:, 2:].copy()
        kinds, ransac, thr, before = self.kinds, self.ransac, self.threshold, self.pairs.copy()

        def done(est) -> None:
            if not np.array_equal(before, self.pairs) or kinds != self.kinds:
                self.info.emit("the pairs or cameras changed while F was estimated: "
                               "estimate again")
                return
            self._estimated(est)

        return self._run("Estimating F", lambda progress, cancel: ep.estimate_pair(
            px1, px2, kinds, ransac=ransac, threshold=thr, progress=progress, cancel=cancel),
            done)

    def _estimated(self, est) -> None:
        self.estimate, self.stale = est, False
        self.status = np.where(est.inliers, INLIER, OUTLIER).astype(np.int8)
        self.resid = np.asarray(est.residuals, float)
        s = est.summary()
        self.changed.emit()
        self.result_ready.emit(est)
        self.info.emit(f"F estimated: {s['n_inliers']}/{s['n']} inliers, RMS {s['rms_px']:.3g} px")

    # --- calibration ---------------------------------------------------------------------------
    def _note_calibration(self, text: str, refused: bool) -> None:
        self.calibration_text = (text, refused)
        self.calibrated.emit(text, refused)

    def _show(self, outcome: calibration.Outcome) -> None:
        """Announce a calibration result (also as a status note) and keep its intrinsics."""
        self._note_calibration(outcome.text, outcome.refused)
        line = texts.plain(outcome.text)
        self.info.emit("refused: " + line if outcome.refused else line)
        if outcome.para is not None:
            self.para = outcome.para
            p = outcome.para
            self.inputs_suggested.emit({"para": (p.r, p.x0, p.y0)})
            self.overlay_changed.emit()

    def calibrate_from_homography(self, plane) -> None:
        """Para intrinsics from the plane homography of plane ``plane``'s pairs (not the
        outliers of a current F)."""
        use = self.planes == plane
        if self.estimate is not None and not self.stale and len(self.status) == len(use):
            use &= self.status != OUTLIER
        self._show(calibration.from_homography(self.kinds, self.pairs, use, plane, self.truth))

    def calibrate_from_centre(self, x0: float, y0: float) -> None:
        """Para intrinsics from F and the known image centre (x0, y0) px."""
        self._show(calibration.from_centre(self.estimate, self.para_side(), (x0, y0), self.truth))

    def calibrate_from_one_f(self) -> None:
        """Para intrinsics from F alone: refused with the reason."""
        self._show(calibration.from_one_f(self.estimate, self.para_side(), self.truth))

    def transfer_focal(self, para: tuple[float, float, float],
                       principal: tuple[float, float]) -> None:
        """Perspective focal length from F and the para intrinsics (r, x0, y0) px, with the
        perspective principal point (cx, cy) px."""
        self._show(calibration.focal_transfer(self.estimate, self.kinds, para, principal,
                                              self.truth))

    # --- session -------------------------------------------------------------------------------
    def gui_state(self, inputs: dict | None = None) -> dict:
        """Everything the step holds as plain JSON (``saved.py``); inputs: the values the
        user typed (keys ``targets``, ``centre``, ``para``, ``principal``)."""
        if self.paths == [None, None]:
            return {}
        cal = self.calibration_text
        results = {"estimate": None if self.estimate is None else estimate_dict(self.estimate),
                   "stale": self.stale, "f_hint": self.f_hint,
                   "para": None if self.para is None else [self.para.r, self.para.x0,
                                                            self.para.y0],
                   "calibration": [cal[0], bool(cal[1])]}
        inputs = {k: [float(x) for x in v] if k != "targets" else list(v)
                  for k, v in (inputs or {}).items()}
        return {"version": SAVED_VERSION, "images": self.paths, "kinds": list(self.kinds),
                "pairs": self.pairs.round(4).tolist(), "planes": self.planes.tolist(),
                "ransac": self.ransac, "threshold": self.threshold, "inputs": inputs,
                "results": results, "truth": self.truth}

    def restore_gui_state(self, d: dict) -> None:
        """Bring back a step saved by :meth:`gui_state` (a malformed one is ignored, with a
        note); the typed values come back through ``inputs_suggested``."""
        saved, why = saved_pair(d, KIND_LABEL)
        if saved is None:
            self.info.emit(f"Mixed cameras: the saved state is ignored ({why})")
            return
        self.set_kinds(*saved.kinds)
        for side, p in zip((1, 2), saved.images):
            if p and Path(p).is_file():
                self.load_image(side, p)
        self.ransac, self.threshold = saved.ransac, saved.threshold
        self.undo_stack.clear()
        self.pairs, self.planes = saved.pairs, saved.planes
        self._clear_estimate()
        self.truth, self.f_hint = saved.truth, saved.f_hint or self.f_hint
        if saved.estimate is not None:
            est = saved.estimate
            self.estimate = est
            self.stale = saved.stale or len(est.inliers) != len(self.pairs)
            if not self.stale:
                self.status = np.where(est.inliers, INLIER, OUTLIER).astype(np.int8)
                self.resid = np.asarray(est.residuals, float)
        self.para = saved.para
        self._note_calibration(*saved.calibration)
        if saved.inputs:
            self.inputs_suggested.emit(saved.inputs)
        self.changed.emit()
        self.overlay_changed.emit()

    def reset(self) -> None:
        """A different session: forget the pair (restore_gui_state brings a saved one back)."""
        self.cancel()
        self.undo_stack.clear()
        self._forget()
        self.set_pending(None)
        self.cleared.emit()
        self.changed.emit()
