"""Detection review, the state and the calls: the image on show, its residuals under
the model in use, and every correction (move, delete, add, reject/restore,
re-detect) as an undoable ``core.edits`` command on the session's undo stack.

    p = ReviewPresenter(ctx)
    p.set_current("img03.png")
    p.move_point(7, 412.5, 230.25)      # False (and ctx.error) when the core refuses
    p.redetect({"fallbacks": False, "rectify": False, "mirrored": False})
"""
from __future__ import annotations

import cv2
import numpy as np
from PySide6.QtCore import QObject, Signal

from app.job_control import JobControl
from app.jobs import LatestOnly
from app.steps.perspective.presenter import ViewRequest, render
from app.undo import push_edit
from core.edits import (AddPoint, DeletePoint, EditError, MovePoint, RedetectImage, RejectImage,
                        RestoreImage)
from core.matches import (AUTO, EDITED, FLAG_RESIDUAL_OUTLIER, FLAG_UNSTABLE, REJECTED,
                          STATUS_NAMES)
from core.models import ParametricModel
from core.targets import Chessboard, DetectOptions, TargetError, detect_image, parse_target
from core.targets.chessboard import edge_width

USABLE = ("ok", "partial")
PREVIEW_FOV, PREVIEW_SIZE = 100.0, (400, 300)   # the undistorted preview: deg, (w, h) px
PREVIEW_STEP = 8                                 # px: a model that projects by search
QUALITY = (("coverage", "coverage"), ("refine_rms_px", "refinement RMS px"), ("method", "method"))


def image_status(im) -> str:
    """The review status of an image: auto / edited / rejected / failed."""
    if im.detection not in USABLE and not len(im):
        return "failed"
    if im.status == REJECTED:
        return "rejected"
    if im.status == EDITED or (im.point_status == EDITED).any() or (im.point_status == REJECTED).any():
        return "edited"
    return "auto"


class ReviewPresenter(QObject):
    """Signals: ``image_requested(image_id)`` (a re-detection landed on another image than
    the one on show: show it); the re-detection's own are those of ``control``."""

    image_requested = Signal(str)
    preview_ready = Signal(str, object)

    def __init__(self, ctx, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        self.control = JobControl(ctx.runner, self)
        self.previewer = LatestOnly(render, self)
        self.previewer.done.connect(self._previewed)
        self.previewer.failed.connect(lambda m: self.ctx.info(f"no undistorted preview: {m}"))
        self._preview: tuple | None = None   # (request, image id) last asked for
        self._edge: tuple | None = None      # (image id, its pixels' bytes, edge width px)
        self.current: str | None = None
        self.control.failed.connect(lambda m: self.ctx.error(f"re-detection failed: {m}"))

    # --- state -------------------------------------------------------------------------------
    def set_current(self, image_id: str | None) -> bool:
        """Show ``image_id`` (None: none); True when it is another image than before."""
        changed = image_id != self.current
        self.current = image_id
        return changed

    def image(self):
        """The ImageMatches on show, or None."""
        return self.ctx.state.matches.images.get(self.current) if self.current is not None else None

    @staticmethod
    def unstable(im) -> np.ndarray:
        """(N,) bool: detected corners whose refinement was unstable and that are left
        out of calibration (weight 0, docs/algorithms.md §6.1) until the user moves or
        restores them."""
        return ((np.asarray(im.point_flags) & FLAG_UNSTABLE) != 0) & (im.point_status == AUTO)

    def n_unstable(self) -> int:
        """Unstable corners over the images calibration uses."""
        return int(sum(self.unstable(im).sum() for im in self.ctx.state.matches.accepted()))

    def flagged(self, im) -> np.ndarray:
        """(N,) bool: points flagged as residual outliers (``core.calib.outliers``): by the
        calibration of the model in use (left out of its final fit) or, in the match set,
        by the ``FLAG_RESIDUAL_OUTLIER`` bit."""
        f = (np.asarray(im.point_flags) & FLAG_RESIDUAL_OUTLIER) != 0
        _name, cal = self.ctx.state.chosen_calibration()
        o = getattr(cal, "outliers", {}).get(im.image_id) if cal is not None else None
        if o is not None and len(o) == len(im):
            f = f | np.asarray(o, bool).reshape(-1)
        return f

    def n_flagged(self, image_id: str | None = None) -> int:
        """Flagged points of one image, or over every image (None)."""
        ms = self.ctx.state.matches
        ims = [ms[image_id]] if image_id is not None else ms.images.values()
        return int(sum(self.flagged(im).sum() for im in ims))

    def next_flagged(self, after: int | None, step: int = 1) -> int | None:
        """The index of the flagged point of the image on show after (``step`` = -1: before)
        point ``after``, cycling; None when the image has none."""
        im = self.image()
        idx = np.flatnonzero(self.flagged(im)) if im is not None else np.zeros(0, int)
        if not len(idx):
            return None
        if after is None:
            return int(idx[0] if step > 0 else idx[-1])
        later = idx[idx > after] if step > 0 else idx[idx < after][::-1]
        return int(later[0]) if len(later) else int(idx[0] if step > 0 else idx[-1])

    def rms_lines(self, image_id: str) -> list[str]:
        """The residual RMS figures, each saying what it is: of this image with and without
        its flagged outliers, and the model's summary figure over all its images."""
        name, cal = self.ctx.state.chosen_calibration()
        if cal is None or self.residuals(image_id) is None:
            return []
        k = int(np.asarray(cal.outliers.get(image_id, []), bool).sum())
        inl = cal.rms_px(image_ids=[image_id])
        this = f"this image: RMS {inl:.3f} px"
        if k:
            this += (f" without its {k} flagged, "
                     f"{cal.rms_px(image_ids=[image_id], include_outliers=True):.3f} px with them")
        return [f"<br><b>residuals under {name}</b> (the model in use)", this,
                f"all {len(cal.residuals_px)} images, flagged left out: RMS {cal.rms_px():.3f} px "
                "(the summary figure of Pose chaining / Comparison)"] + self.other_models_lines()

    def other_models_lines(self) -> list[str]:
        """The summary figure (and flagged count) of each calibrated model that is not the
        one in use (Pose chaining's badge shows the generic model's, say): not drawn here."""
        name, _cal = self.ctx.state.chosen_calibration()
        parts = []
        for other, c in self.ctx.state.calibrations.items():
            if other != name and hasattr(c, "rms_px"):
                k = c.n_outliers()
                parts.append(f"{other} {c.rms_px():.3f} px" + (f" ({k} flagged)" if k else ""))
        return ([f"<span style='color:#9aa0a6'>other models, all images (not drawn): "
                 f"{', '.join(parts)}</span>"] if parts else [])

    def residuals(self, image_id: str) -> np.ndarray | None:
        """(N,) residual lengths px of this image under the model in use, or None."""
        _name, cal = self.ctx.state.chosen_calibration()
        if cal is None or image_id not in getattr(cal, "residuals_px", {}):
            return None
        r = np.asarray(cal.residuals_px[image_id], float)
        if len(r) != len(self.ctx.state.matches[image_id]):
            return None
        return np.linalg.norm(r, axis=1)

    def edge_width(self, image) -> float:
        """OpenCV's edge width (px; :func:`core.targets.chessboard.edge_width`) of the
        chessboard on show in ``image`` (its (H, W) grey or (H, W, 3) RGB uint8 pixels, as
        the image cache holds them), measured when asked (it is not part of detection) and
        kept until its corners change; NaN without ``image`` or the whole board."""
        im = self.image()
        if image is None:
            return float("nan")
        key = (im.image_id, im.pixels.tobytes())
        if self._edge is None or self._edge[:2] != key:
            width = float("nan")
            try:
                target = parse_target(self.ctx.state.matches.target)
            except TargetError:
                target = None
            if (isinstance(target, Chessboard) and len(im) == len(target)
                    and np.array_equal(im.point_ids, target.ids)):
                gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
                width = edge_width(gray, target.pattern_size, im.pixels)
            self._edge = (*key, width)
        return self._edge[2]

    def describe(self, selected: int | None, image=None) -> list[str]:
        """HTML lines on the image on show (``image``: its pixels, for the edge width) and
        its point ``selected``."""
        im = self.image()
        q = im.quality or {}
        lines = [f"<b>{im.image_id}</b>",
                 f"detection: {im.detection}" + (f" — {im.reason}" if im.reason else ""),
                 f"status: {STATUS_NAMES.get(im.status, im.status)}",
                 f"points: {int(im.active_mask.sum())} active of {len(im)}"]
        width = self.edge_width(image)
        if np.isfinite(width):
            lines.append(f"edge width px: {width:.3f}")
        for key, label in QUALITY:
            if key in q:
                v = q[key]
                lines.append(f"{label}: {v:.3f}" if isinstance(v, float) else f"{label}: {v}")
        unstable = self.unstable(im)
        if unstable.any():
            lines.append(f"unstable corners: {int(unstable.sum())} (left out of calibration)")
        flagged = self.flagged(im)
        if flagged.any():
            lines.append(f"<span style='color:#ff5050'>flagged: {int(flagged.sum())} residual "
                         "outliers</span> (red rings; F steps through them)")
        res = self.residuals(im.image_id)
        lines += self.rms_lines(im.image_id)
        if selected is not None and selected < len(im):
            u, v = im.pixels[selected]
            lines.append(f"<br><b>point {selected}</b>: target id {int(im.point_ids[selected])}, "
                         f"({u:.2f}, {v:.2f}) px, {STATUS_NAMES.get(int(im.point_status[selected]))}")
            X = im.points[selected]
            lines.append(f"target ({X[0]:g}, {X[1]:g}, {X[2]:g})")
            sig = float(im.sigma_px[selected])
            if np.isfinite(sig):
                lines.append(f"corner σ {sig:.3f} px")
            if unstable[selected]:
                lines.append("refinement unstable: left out of calibration (move it to use it)")
            if flagged[selected]:
                lines.append("flagged residual outlier: left out of the model's final fit")
            if res is not None and np.isfinite(res[selected]):
                lines.append(f"residual {res[selected]:.3f} px")
        return lines

    def request_preview(self, image) -> str:
        """Render the image on show undistorted (a PREVIEW_FOV° pinhole view straight
        ahead of the model in use) in the background; "" when asked, else why not.
        ``preview_ready(image_id, rgb (H, W, 3) uint8)`` follows."""
        name, cal = self.ctx.state.chosen_calibration()
        if cal is None or image is None or self.current is None:
            return "no model in use yet: calibrate one first"
        if cal.kind != "central":
            return f"{name} is {cal.kind}: its views are in Perspective views (a scene depth)"
        step = None if isinstance(cal.model, ParametricModel) else PREVIEW_STEP
        req = ViewRequest(cal.model, image, PREVIEW_FOV, 0.0, 0.0, 0.0, PREVIEW_SIZE, step)
        self._preview = (req, self.current)
        self.previewer.submit(req)
        return ""

    def _previewed(self, request, result) -> None:
        if self._preview is not None and request is self._preview[0]:
            self.preview_ready.emit(self._preview[1], result[0])

    def missing_ids(self) -> list[int]:
        """Target point ids not present (or rejected) in the current image."""
        im = self.image()
        try:
            target = parse_target(self.ctx.state.matches.target)
        except TargetError:
            return []
        have = set(int(i) for i in im.point_ids[im.active_mask])
        return [int(i) for i in target.ids if int(i) not in have]

    # --- edits ---------------------------------------------------------------------------------
    def push(self, command, image_id: str | None = None) -> bool:
        """Apply a core edit of ``image_id`` (default: the image on show) and push it;
        False (and ctx.error) when the core refuses it."""
        try:
            push_edit(self.ctx.state, command, image_id or self.current)
        except EditError as e:
            self.ctx.error(str(e))
            return False
        return True

    def move_point(self, index: int, u: float, v: float) -> bool:
        return self.current is not None and self.push(MovePoint(self.current, index, (u, v)))

    def delete_point(self, index: int) -> bool:
        return self.current is not None and self.push(DeletePoint(self.current, index))

    def add_point(self, u: float, v: float, point_id: int) -> bool:
        if self.current is None:
            return False
        try:
            X = parse_target(self.ctx.state.matches.target).points_of([point_id])[0]
        except (TargetError, KeyError) as e:
            self.ctx.error(str(e))
            return False
        return self.push(AddPoint(self.current, (u, v), point_id, X))

    def rejected(self) -> bool:
        im = self.image()
        return im is not None and im.status == REJECTED

    def reject_image(self) -> bool:
        return self.current is not None and not self.rejected() and self.push(RejectImage(self.current))

    def restore_image(self) -> bool:
        return self.current is not None and self.rejected() and self.push(RestoreImage(self.current))

    def toggle_reject(self) -> None:
        if self.rejected():
            self.restore_image()
        else:
            self.reject_image()

    def redetect(self, options: dict):
        """Re-detect the current image in the background with ``options``; returns the job."""
        iid, im = self.current, self.image()
        if not im.path:
            self.ctx.error(f"{iid} has no image file to detect in")
            return None
        try:
            target = parse_target(self.ctx.state.matches.target)
        except TargetError as e:
            self.ctx.error(str(e))
            return None
        opts, path = DetectOptions(**options), im.path

        def work(progress, cancel):
            progress(0, 1, f"re-detecting {iid}")
            return detect_image(path, target, opts, image_id=iid)

        job = self.control.start(f"Re-detecting {iid}", work)
        if job is not None:
            job.signals.finished.connect(lambda new_im: self._redetected(iid, new_im))
        return job

    def _redetected(self, iid: str, new_im) -> None:
        if new_im.detection not in USABLE:
            self.ctx.error(f"re-detection of {iid} found nothing: {new_im.reason or new_im.detection}")
            return
        if self.current != iid:
            self.image_requested.emit(iid)
        self.push(RedetectImage(iid, new_im), iid)
        self.ctx.info(f"{iid} re-detected: {len(new_im)} points")

    def badge(self) -> str:
        ms = self.ctx.state.matches
        if not ms.images:
            return "nothing detected"
        n, k = self.n_unstable(), self.n_flagged()
        return (f"{len(ms.accepted())}/{len(ms)} usable" + (f", {n} unstable corners" if n else "")
                + (f", {k} flagged" if k else ""))
