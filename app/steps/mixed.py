"""Step "Mixed cameras": epipolar geometry of two images taken by different kinds of camera.

Spec ``mixed-epipolar.md`` §7. Load an image pair and choose each camera's kind
(perspective, affine, para-catadioptric, hyperbolic, division distortion); the
catalogue entry of the pair (size and lifting of F, rank, dof, minimum count) is shown
at once, and a pair without a bilinear form is refused with the reason. Import
correspondences (CSV ``u1,v1,u2,v2[,plane]``), detect them (chessboards through
``core.targets``, one plane per board; or SIFT matching) and edit them by clicking (Edit:
click image 1 then image 2 to add a pair; drag a point to move it; Del removes the
selected pair; Undo / Redo). Estimate F (linear, or LO-RANSAC) in the background with
inliers green and outliers red and the epipolar distances in pixels; in Explore mode a
click in one image draws its epipolar line, circle, conic or line pair in the other,
with the epipoles. The calibration box runs the para self-calibration from a plane
homography, from F plus a known image centre, the refused "para from one F" with its
reason, and the calibration transfer (perspective focal length from a calibrated para
camera). The pair and its correspondences are saved with the session.
"""
from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import cv2
import numpy as np
from PySide6.QtCore import Qt
from PySide6.QtGui import QKeySequence, QShortcut, QUndoCommand, QUndoStack
from PySide6.QtWidgets import (QButtonGroup, QCheckBox, QComboBox, QDoubleSpinBox, QFileDialog,
                               QFormLayout, QGridLayout, QGroupBox, QHBoxLayout, QLabel,
                               QLineEdit, QProgressBar, QPushButton, QRadioButton, QScrollArea,
                               QSplitter, QVBoxLayout, QWidget)

from app.steps.base import StepPage
from core import epipolar as ep
from core.matches import AUTO
from widgets.colors import ACCENT_RGB, STATUS_RGB
from widgets.epipolar_view import EpipolarPairView

RESOURCES = Path(__file__).resolve().parent.parent.parent / "resources"
DEMO_PAIR = RESOURCES / "demo" / "mixed"

#: (label, core.epipolar kind)
KINDS = (("Perspective", "persp"), ("Affine", "affine"), ("Para-catadioptric", "para"),
         ("Hyperbolic catadioptric", "hyper"), ("Division distortion", "division"))
KIND_LABEL = dict((k, label) for label, k in KINDS)
LIFT_NAME = {"plain": "plain", "sturm4": "Sturm 4-lift", "veronese6": "Veronese 6-lift"}
UNKNOWN, INLIER, OUTLIER = 0, 1, 2
STATUS_COLOURS = {UNKNOWN: ACCENT_RGB, INLIER: STATUS_RGB[AUTO], OUTLIER: (230, 60, 60)}


def read_pairs_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """Correspondences (N, 4) ``u1,v1,u2,v2`` and plane labels (N,) (−1 where none) from a CSV.

    The header must name u1, v1, u2, v2; an optional ``plane`` column marks coplanar
    pairs. Raises ValueError with a one-line reason.
    """
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(fh)
            cols = [c.strip() for c in (reader.fieldnames or [])]
            missing = [c for c in ("u1", "v1", "u2", "v2") if c not in cols]
            if missing:
                raise ValueError(f"{Path(path).name}: the header must name u1,v1,u2,v2 "
                                 f"(missing {','.join(missing)})")
            rows, planes = [], []
            for line, row in enumerate(reader, start=2):
                row = {k.strip(): v for k, v in row.items() if k is not None}
                try:
                    rows.append([float(row[c]) for c in ("u1", "v1", "u2", "v2")])
                    planes.append(int(float(row["plane"])) if (row.get("plane") or "").strip() else -1)
                except (TypeError, ValueError):
                    raise ValueError(f"{Path(path).name}: line {line}: u1,v1,u2,v2 must be "
                                     "numbers") from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise ValueError(f"cannot read {path}: {e}") from None
    a = np.array(rows, float).reshape(-1, 4)
    if not np.isfinite(a).all():
        raise ValueError(f"{Path(path).name}: pixels must be finite numbers")
    return a, np.array(planes, int)


def write_pairs_csv(path, pairs: np.ndarray, planes: np.ndarray) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["u1", "v1", "u2", "v2", "plane"])
        for r, p in zip(pairs, planes):
            w.writerow([f"{x:.4f}" for x in r] + [int(p)])


def _mask_board(gray: np.ndarray, px: np.ndarray) -> np.ndarray:
    """The image with a found board's region (its corners' hull, grown by 30 %) greyed out,
    so that a smaller board spec cannot be found inside it."""
    hull = cv2.convexHull(px.astype(np.float32)).reshape(-1, 2)
    c = hull.mean(axis=0)
    grown = (c + 1.3 * (hull - c)).round().astype(np.int32)
    out = gray.copy()
    cv2.fillConvexPoly(out, grown, int(np.median(gray)))
    return out


def detect_boards(img1: np.ndarray, img2: np.ndarray, specs: list[str], progress=None, cancel=None):
    """Chessboard (or any core.targets target) corners matched by id in both images.

    specs: target spec strings, one board each (the board's index is its plane label);
    boards are searched in the given order and each found board is masked before the
    next spec is searched. Returns (pairs (N, 4), planes (N,), notes list[str]).
    """
    from core.jobs import Reporter
    from core.targets.detect import detect_image
    from core.targets.targets import parse_target

    targets = [parse_target(s) for s in specs]
    grays = [cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) if im.ndim == 3 else im.copy() for im in (img1, img2)]
    rep = Reporter(progress, cancel, total=2 * len(targets))
    pairs, planes, notes = [], [], []
    for k, (spec, target) in enumerate(zip(specs, targets)):
        found = []
        for side in (0, 1):
            res = detect_image(grays[side], target, image_id=f"image{side + 1}")
            rep.step(f"{spec} in image {side + 1}: {res.detection}")
            ok = res.detection in ("ok", "partial") and len(res.pixels) > 0
            found.append(res if ok else None)
            if ok:
                grays[side] = _mask_board(grays[side], res.pixels)
        if found[0] is None or found[1] is None:
            missing = " and ".join(f"image {s + 1}" for s in (0, 1) if found[s] is None)
            notes.append(f"{spec}: not found in {missing}")
            continue
        ids, i1, i2 = np.intersect1d(found[0].point_ids, found[1].point_ids, return_indices=True)
        pairs.append(np.hstack([found[0].pixels[i1], found[1].pixels[i2]]))
        planes.append(np.full(len(ids), k))
        notes.append(f"{spec}: {len(ids)} corners")
    if not pairs:
        raise ValueError("no board was found in both images: " + "; ".join(notes))
    return np.vstack(pairs), np.concatenate(planes), notes


def match_features(img1: np.ndarray, img2: np.ndarray, ratio: float = 0.75, progress=None,
                   cancel=None) -> np.ndarray:
    """SIFT matches (N, 4) ``u1,v1,u2,v2``: Lowe's ratio test both ways, mutual best only."""
    from core.jobs import Reporter

    rep = Reporter(progress, cancel, total=3)
    sift = cv2.SIFT_create(nfeatures=4000)
    g = [cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) if im.ndim == 3 else im for im in (img1, img2)]
    (k1, d1), (k2, d2) = (sift.detectAndCompute(x, None) for x in g)
    rep.step(f"{len(k1)} and {len(k2)} SIFT features")
    if d1 is None or d2 is None or len(k1) < 2 or len(k2) < 2:
        raise ValueError("too few SIFT features in one of the images")
    bf = cv2.BFMatcher(cv2.NORM_L2)

    def good(a, b):
        out = {}
        for m in bf.knnMatch(a, b, k=2):
            if len(m) == 2 and m[0].distance < ratio * m[1].distance:
                out[m[0].queryIdx] = m[0].trainIdx
        return out

    fwd = good(d1, d2)
    rep.step(f"{len(fwd)} ratio-test matches")
    back = good(d2, d1)
    keep = [(i, j) for i, j in fwd.items() if back.get(j) == i]
    rep.step(f"{len(keep)} mutual matches")
    if not keep:
        raise ValueError("no SIFT feature matches both ways between the two images")
    # pixel centres: OpenCV keypoints use the same convention (origin at the first pixel's centre)
    return np.array([[*k1[i].pt, *k2[j].pt] for i, j in keep], float)


def clip_to_disc(polylines, centre, radius: float) -> list[np.ndarray]:
    """The parts (K, 2) of polylines that lie inside a disc (e.g. a para image's mirror rim)."""
    out = []
    for P in polylines:
        inside = np.hypot(P[:, 0] - centre[0], P[:, 1] - centre[1]) <= radius
        edges = np.flatnonzero(np.diff(np.concatenate([[0], inside.astype(int), [0]])))
        out += [P[a:b] for a, b in zip(edges[::2], edges[1::2]) if b - a >= 2]
    return out


class PairsEdit(QUndoCommand):
    """One edit of the correspondences: the whole table before and after (small arrays)."""

    def __init__(self, page: "MixedPage", text: str, before: tuple, after: tuple):
        super().__init__(text)
        self.page, self.before, self.after = page, before, after

    def redo(self) -> None:
        self.page._apply(self.after)

    def undo(self) -> None:
        self.page._apply(self.before)


class MixedPage(StepPage):
    key = "mixed"
    title = "Mixed cameras"

    def __init__(self, ctx, parent=None):
        super().__init__(ctx, parent)
        self.paths: list[str | None] = [None, None]
        self.images: list[np.ndarray | None] = [None, None]
        self.pairs = np.zeros((0, 4))
        self.planes = np.zeros(0, int)
        self.status = np.zeros(0, np.int8)
        self.resid = np.zeros(0)
        self.estimate = None          # core.epipolar.PairEstimate of the current kinds
        self.stale = False            # the pairs changed since the estimate
        self.truth: dict | None = None  # ground truth of the demo pair
        self.para: ep.ParaIntrinsics | None = None  # last recovered para intrinsics
        self.query = None             # (side, u, v) of the last click in Explore mode
        self.pending = None           # (side, u, v): first click of a pair being added
        self.job = None
        self.undo_stack = QUndoStack(self)
        self._build()
        extra = QPushButton("Load two images…")
        extra.clicked.connect(self.load_pair_dialog)
        self.empty.layout().insertWidget(3, extra, 0, Qt.AlignmentFlag.AlignHCenter)
        ctx.state.reset.connect(self._session_reset)
        self.show_empty("Epipolar geometry of two different cameras — e.g. a para-catadioptric "
                        "and a perspective view of one scene: load the two images (or open the "
                        "demo pair), choose each camera's kind, then import, detect or click "
                        "correspondences.", "Open the demo pair", self.open_demo_pair)

    # --- layout ------------------------------------------------------------------------------
    def _build(self) -> None:
        lay = QHBoxLayout(self.content)
        lay.setContentsMargins(0, 0, 0, 0)
        split = QSplitter(Qt.Orientation.Horizontal)
        panel = QWidget()
        pl = QVBoxLayout(panel)
        pl.setContentsMargins(0, 0, 6, 0)

        cams = QGroupBox("Cameras")
        cg = QGridLayout(cams)
        self.kind_box, self.load_btn = {}, {}
        for side in (1, 2):
            cg.addWidget(QLabel(f"Image {side}"), side - 1, 0)
            box = QComboBox()
            for label, kind in KINDS:
                box.addItem(label, kind)
            box.currentIndexChanged.connect(self._kinds_changed)
            cg.addWidget(box, side - 1, 1)
            btn = QPushButton("Load…")
            btn.clicked.connect(lambda _c=False, s=side: self.load_image_dialog(s))
            cg.addWidget(btn, side - 1, 2)
            self.kind_box[side], self.load_btn[side] = box, btn
        self.spec_label = QLabel()
        self.spec_label.setWordWrap(True)
        cg.addWidget(self.spec_label, 2, 0, 1, 3)
        demo = QPushButton("Open the demo pair")
        demo.clicked.connect(self.open_demo_pair)
        cg.addWidget(demo, 3, 0, 1, 3)
        pl.addWidget(cams)

        corr = QGroupBox("Correspondences")
        kl = QVBoxLayout(corr)
        self.count_label = QLabel()
        kl.addWidget(self.count_label)
        row = QHBoxLayout()
        self.import_btn = QPushButton("Import CSV…")
        self.import_btn.clicked.connect(self.import_dialog)
        self.export_btn = QPushButton("Export CSV…")
        self.export_btn.clicked.connect(self.export_dialog)
        row.addWidget(self.import_btn)
        row.addWidget(self.export_btn)
        kl.addLayout(row)
        self.targets_edit = QLineEdit("chessboard:9x6:25mm")
        self.targets_edit.setToolTip("Target specs, comma separated: one board each (a plane each)")
        kl.addWidget(self.targets_edit)
        row = QHBoxLayout()
        self.detect_btn = QPushButton("Detect boards")
        self.detect_btn.clicked.connect(self.detect)
        self.sift_btn = QPushButton("Match SIFT features")
        self.sift_btn.clicked.connect(self.match_sift)
        row.addWidget(self.detect_btn)
        row.addWidget(self.sift_btn)
        kl.addLayout(row)
        self.explore_radio = QRadioButton("Explore: a click draws its epipolar curve")
        self.edit_radio = QRadioButton("Edit: click image 1, then image 2, to add a pair")
        self.explore_radio.setChecked(True)
        group = QButtonGroup(self)
        group.addButton(self.explore_radio)
        group.addButton(self.edit_radio)
        self.edit_radio.toggled.connect(lambda _on: self._set_pending(None))
        kl.addWidget(self.explore_radio)
        kl.addWidget(self.edit_radio)
        row = QHBoxLayout()
        self.delete_btn = QPushButton("Delete pair")
        self.delete_btn.setToolTip("Delete the selected pair (Del)")
        self.delete_btn.clicked.connect(self.delete_selected)
        self.undo_btn = QPushButton("Undo")
        self.undo_btn.clicked.connect(self.undo_stack.undo)
        self.redo_btn = QPushButton("Redo")
        self.redo_btn.clicked.connect(self.undo_stack.redo)
        self.undo_stack.canUndoChanged.connect(self.undo_btn.setEnabled)
        self.undo_stack.canRedoChanged.connect(self.redo_btn.setEnabled)
        self.undo_btn.setEnabled(False)
        self.redo_btn.setEnabled(False)
        for b in (self.delete_btn, self.undo_btn, self.redo_btn):
            row.addWidget(b)
        kl.addLayout(row)
        pl.addWidget(corr)

        fund = QGroupBox("Fundamental matrix")
        fl = QVBoxLayout(fund)
        row = QHBoxLayout()
        self.ransac_box = QCheckBox("RANSAC, threshold")
        self.ransac_box.setChecked(True)
        self.threshold = QDoubleSpinBox()
        self.threshold.setRange(0.05, 50.0)
        self.threshold.setValue(1.5)
        self.threshold.setSuffix(" px")
        self.threshold.setSingleStep(0.25)
        row.addWidget(self.ransac_box)
        row.addWidget(self.threshold)
        row.addStretch(1)
        fl.addLayout(row)
        row = QHBoxLayout()
        self.estimate_btn = QPushButton("Estimate F")
        self.estimate_btn.setObjectName("primary")
        self.estimate_btn.clicked.connect(self.estimate_f)
        self.cancel_btn = QPushButton("Cancel")
        self.cancel_btn.setEnabled(False)
        self.cancel_btn.clicked.connect(self.cancel)
        self.progress = QProgressBar()
        self.progress.setRange(0, 1)
        self.progress.setValue(0)
        row.addWidget(self.estimate_btn)
        row.addWidget(self.cancel_btn)
        row.addWidget(self.progress, 1)
        fl.addLayout(row)
        pl.addWidget(fund)

        cal = QGroupBox("Calibration")
        gl = QVBoxLayout(cal)
        row = QHBoxLayout()
        row.addWidget(QLabel("Plane"))
        self.plane_box = QComboBox()
        row.addWidget(self.plane_box, 1)
        self.homog_btn = QPushButton("Para from plane H")
        self.homog_btn.setToolTip("Estimate the 3×4 plane homography para → other view from the "
                                  "plane's pairs (≥ 6) and read (r, x0, y0) from its null vector")
        self.homog_btn.clicked.connect(self.calibrate_from_homography)
        row.addWidget(self.homog_btn)
        gl.addLayout(row)
        row = QHBoxLayout()
        row.addWidget(QLabel("Centre"))
        self.cx0, self.cy0 = self._spin(0, 1e5, 0.0), self._spin(0, 1e5, 0.0)
        row.addWidget(self.cx0)
        row.addWidget(self.cy0)
        self.centre_btn = QPushButton("Para from F + centre")
        self.centre_btn.setToolTip("One F and a known image centre (e.g. the mirror-rim fit) fix r")
        self.centre_btn.clicked.connect(self.calibrate_from_centre)
        row.addWidget(self.centre_btn)
        gl.addLayout(row)
        self.one_f_btn = QPushButton("Para from this F alone")
        self.one_f_btn.setToolTip("Refused: one F leaves a one-parameter family of para intrinsics")
        self.one_f_btn.clicked.connect(self.calibrate_from_one_f)
        gl.addWidget(self.one_f_btn)
        form = QFormLayout()
        prow = QHBoxLayout()
        self.pr, self.px0, self.py0 = (self._spin(0, 1e5, 0.0) for _ in range(3))
        for w in (self.pr, self.px0, self.py0):
            prow.addWidget(w)
        form.addRow("Para r, x0, y0", prow)
        krow = QHBoxLayout()
        self.kcx, self.kcy = self._spin(-1e5, 1e5, 0.0), self._spin(-1e5, 1e5, 0.0)
        krow.addWidget(self.kcx)
        krow.addWidget(self.kcy)
        form.addRow("Principal point", krow)
        gl.addLayout(form)
        self.focal_btn = QPushButton("Transfer: perspective focal from the para camera")
        self.focal_btn.clicked.connect(self.transfer_focal)
        gl.addWidget(self.focal_btn)
        pl.addWidget(cal)
        pl.addStretch(1)

        scroll = QScrollArea()
        scroll.setWidget(panel)
        scroll.setWidgetResizable(True)
        scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        scroll.setMinimumWidth(410)
        split.addWidget(scroll)
        right = QWidget()
        rl = QVBoxLayout(right)
        rl.setContentsMargins(6, 0, 0, 0)
        self.view = EpipolarPairView()
        self.view.image_clicked.connect(self._image_clicked)
        self.view.pair_selected.connect(self._pair_selected)
        self.view.point_moved.connect(self._point_moved)
        rl.addWidget(self.view, 1)
        self.pick_label = QLabel("")
        rl.addWidget(self.pick_label)
        results = QHBoxLayout()
        self.f_label, self.cal_label = QLabel("No F yet."), QLabel("")
        for title, label in (("Fundamental matrix", self.f_label), ("Calibration", self.cal_label)):
            box = QGroupBox(title)
            bl = QVBoxLayout(box)
            label.setWordWrap(True)
            label.setAlignment(Qt.AlignmentFlag.AlignTop | Qt.AlignmentFlag.AlignLeft)
            label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
            label.setMinimumHeight(118)
            bl.addWidget(label)
            results.addWidget(box, 1)
        rl.addLayout(results)
        hint = QLabel("Green: inlier · red: outlier · blue: not estimated yet · yellow: epipolar "
                      "curve (solid + dashed: the two lines of a hyperbolic view's line pair) · magenta ×: epipoles · dashed "
                      "blue circle: para horizon (radius r) of the recovered intrinsics.")
        hint.setObjectName("hint")
        hint.setWordWrap(True)
        rl.addWidget(hint)
        split.addWidget(right)
        split.setStretchFactor(1, 1)
        split.setSizes([420, 1000])
        lay.addWidget(split)
        for seq in ("Delete", "Backspace"):
            sc = QShortcut(QKeySequence(seq), self)
            sc.setContext(Qt.ShortcutContext.WidgetWithChildrenShortcut)
            sc.activated.connect(self.delete_selected)
        self._kinds_changed()

    @staticmethod
    def _spin(lo: float, hi: float, value: float) -> QDoubleSpinBox:
        s = QDoubleSpinBox()
        s.setRange(lo, hi)
        s.setDecimals(2)
        s.setValue(value)
        s.setMinimumWidth(72)
        return s

    # --- state ---------------------------------------------------------------------------------
    def kinds(self) -> tuple[str, str]:
        return self.kind_box[1].currentData(), self.kind_box[2].currentData()

    def set_kinds(self, k1: str, k2: str) -> None:
        for side, k in ((1, k1), (2, k2)):
            i = self.kind_box[side].findData(k)
            if i < 0:
                raise ValueError(f"unknown camera kind {k!r}")
            self.kind_box[side].setCurrentIndex(i)

    def pair_spec(self):
        """The catalogue entry of the chosen kinds, or the refusal (NoBilinearForm)."""
        return ep.pair_spec(*self.kinds())

    def para_side(self) -> int | None:
        k1, k2 = self.kinds()
        return 1 if k1 == "para" else 2 if k2 == "para" else None

    def _snapshot(self) -> tuple:
        return (self.pairs.copy(), self.planes.copy(), self.status.copy(), self.resid.copy())

    def _apply(self, snap: tuple) -> None:
        self.pairs, self.planes, self.status, self.resid = (a.copy() for a in snap)
        self.stale = self.estimate is not None
        self._set_pending(None)
        self.redraw()
        self.ctx.state.mark_dirty()
        self.status_changed.emit()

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

    def delete_pair(self, index: int) -> None:
        keep = np.arange(len(self.pairs)) != index
        self._edit("Delete pair", self.pairs[keep], self.planes[keep], self.status[keep],
                   self.resid[keep])
        self.view.select(None)

    def delete_selected(self) -> None:
        i = self.view.selected
        if i is None or not 0 <= i < len(self.pairs):
            self.ctx.info("select a pair first (click one of its points)")
            return
        self.delete_pair(i)

    def move_point(self, side: int, index: int, u: float, v: float) -> None:
        pairs, status, resid = self.pairs.copy(), self.status.copy(), self.resid.copy()
        pairs[index, 2 * side - 2:2 * side] = (u, v)
        status[index], resid[index] = UNKNOWN, np.nan
        self._edit("Move point", pairs, self.planes, status, resid)

    # --- loading -------------------------------------------------------------------------------
    def load_image(self, side: int, path: str) -> bool:
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            self.ctx.error(f"cannot read the image {path}")
            return False
        self.images[side - 1] = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        self.paths[side - 1] = str(path)
        self.truth = None
        self.view.set_image(side, self.images[side - 1])
        self._update_titles()
        self.show_content()
        self.redraw()
        return True

    def load_image_dialog(self, side: int) -> None:
        path, _ = QFileDialog.getOpenFileName(self, f"Image {side}", "",
                                              "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff)")
        if path and self.load_image(side, path):
            self.ctx.state.mark_dirty()

    def load_pair_dialog(self) -> None:
        paths, _ = QFileDialog.getOpenFileNames(self, "Two images (image 1, then image 2)", "",
                                                "Images (*.png *.jpg *.jpeg *.bmp *.tif *.tiff)")
        if not paths:
            return
        if len(paths) != 2:
            self.ctx.error(f"choose exactly two images, got {len(paths)}")
            return
        if self.load_image(1, paths[0]) and self.load_image(2, paths[1]):
            self.ctx.state.mark_dirty()

    def open_demo_pair(self) -> bool:
        """The bundled simulated para + perspective pair with its correspondences."""
        try:
            info = json.loads((DEMO_PAIR / "pair.json").read_text("utf-8"))
            pairs, planes = read_pairs_csv(DEMO_PAIR / info["correspondences"])
        except (OSError, ValueError, KeyError) as e:
            self.ctx.error(f"the demo pair is missing or damaged: {e}")
            return False
        self.set_kinds(*info["cameras"])
        for side in (1, 2):
            if not self.load_image(side, DEMO_PAIR / info["images"][side - 1]):
                return False
        self.undo_stack.clear()
        self.estimate, self.stale, self.para, self.query = None, False, None, None
        self.pairs, self.planes = pairs, planes
        self.status, self.resid = np.zeros(len(pairs), np.int8), np.full(len(pairs), np.nan)
        self.truth = info.get("truth")
        specs = [info["planes"][k] for k in sorted(info.get("planes", {}), key=int)]
        if specs:
            self.targets_edit.setText(", ".join(specs))
            self.targets_edit.setCursorPosition(0)
        self._fill_known_values()
        self.f_label.setText("No F yet: press Estimate F.")
        self.cal_label.setText("")
        self.redraw()
        self.status_changed.emit()
        self.ctx.info(f"demo pair opened: {info.get('title', 'mixed pair')} — {len(pairs)} "
                      "correspondences; press Estimate F")
        return True

    def _fill_known_values(self) -> None:
        """Start values of the calibration inputs: the demo's truth or the image centres."""
        ps = self.para_side()
        sizes = [self.view.image_size(s) for s in (1, 2)]
        if ps is not None and sizes[ps - 1]:
            w, h = sizes[ps - 1]
            p = (self.truth or {}).get("para") or {"r": min(w, h) / 2, "x0": (w - 1) / 2,
                                                     "y0": (h - 1) / 2}
            self.cx0.setValue(p["x0"])
            self.cy0.setValue(p["y0"])
            self.pr.setValue(p["r"])
            self.px0.setValue(p["x0"])
            self.py0.setValue(p["y0"])
        other = 2 if ps == 1 else 1
        if sizes[other - 1]:
            w, h = sizes[other - 1]
            q = (self.truth or {}).get("persp") or {"cx": (w - 1) / 2, "cy": (h - 1) / 2}
            self.kcx.setValue(q["cx"])
            self.kcy.setValue(q["cy"])

    def import_csv(self, path: str) -> bool:
        try:
            pairs, planes = read_pairs_csv(path)
        except ValueError as e:
            self.ctx.error(str(e))
            return False
        self.set_pairs(pairs, planes, "Import correspondences")
        self.ctx.info(f"imported {len(pairs)} correspondences from {Path(path).name}")
        return True

    def import_dialog(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Correspondences (u1,v1,u2,v2)", "",
                                              "CSV (*.csv)")
        if path:
            self.import_csv(path)

    def export_dialog(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self, "Save correspondences", "pairs.csv", "CSV (*.csv)")
        if path:
            try:
                write_pairs_csv(path, self.pairs, self.planes)
            except OSError as e:
                self.ctx.error(f"cannot write {path}: {e}")
                return
            self.ctx.info(f"saved {len(self.pairs)} correspondences to {path}")

    # --- background work ------------------------------------------------------------------------
    def _both_images(self) -> bool:
        if self.images[0] is None or self.images[1] is None:
            self.ctx.error("load both images first")
            return False
        return True

    def _start(self, name: str, fn, on_done) -> None:
        if self.job is not None:
            self.ctx.info("wait for the running job (or cancel it)")
            return
        self.progress.setRange(0, 0)
        for b in (self.estimate_btn, self.detect_btn, self.sift_btn):
            b.setEnabled(False)
        self.cancel_btn.setEnabled(True)
        self.job = self.ctx.runner.start(name, fn, on_done=on_done, on_error=self._job_failed,
                                         on_cancel=lambda: self.ctx.info(f"{name}: cancelled"),
                                         on_progress=self._job_progress)
        self.job.signals.ended.connect(self._job_ended)

    def _job_progress(self, done: int, total: int, _message: str) -> None:
        if total > 0:
            self.progress.setRange(0, total)
            self.progress.setValue(done)

    def _job_failed(self, message: str) -> None:
        self.ctx.error(message)

    def _job_ended(self) -> None:
        self.job = None
        self.progress.setRange(0, 1)
        self.progress.setValue(1)
        self.cancel_btn.setEnabled(False)
        self.detect_btn.setEnabled(True)
        self.sift_btn.setEnabled(True)
        self._update_spec()

    def cancel(self) -> None:
        if self.job is not None:
            self.job.cancel()

    def busy(self) -> bool:
        return self.job is not None

    def detect(self) -> None:
        if not self._both_images():
            return
        specs = [s.strip() for s in self.targets_edit.text().split(",") if s.strip()]
        if not specs:
            self.ctx.error("give the target spec of each board, e.g. chessboard:9x6:25mm")
            return
        img1, img2 = self.images

        def done(res):
            pairs, planes, notes = res
            self.set_pairs(pairs, planes, "Detect boards")
            self.ctx.info(f"{len(pairs)} correspondences from the boards — " + "; ".join(notes))

        self._start("Detecting boards", lambda progress, cancel: detect_boards(
            img1, img2, specs, progress, cancel), done)

    def match_sift(self) -> None:
        if not self._both_images():
            return
        img1, img2 = self.images

        def done(pairs):
            self.set_pairs(pairs, None, "Match SIFT features")
            self.ctx.info(f"{len(pairs)} SIFT matches (expect outliers between different cameras: "
                          "estimate F with RANSAC)")

        self._start("Matching features", lambda progress, cancel: match_features(
            img1, img2, progress=progress, cancel=cancel), done)

    def estimate_f(self) -> None:
        try:
            spec = self.pair_spec()
        except ep.EpipolarError as e:
            self.ctx.error(str(e))
            return
        if len(self.pairs) < spec.min_n:
            self.ctx.error(f"{spec.name}: a {spec.shape[0]}×{spec.shape[1]} F needs at least "
                           f"{spec.min_n} correspondences, there are {len(self.pairs)}")
            return
        px1, px2 = self.pairs[:, :2].copy(), self.pairs[:, 2:].copy()
        kinds, ransac, thr = self.kinds(), self.ransac_box.isChecked(), self.threshold.value()
        snap = self._snapshot()

        def done(est):
            if not np.array_equal(snap[0], self.pairs) or kinds != self.kinds():
                self.ctx.info("the pairs or cameras changed while F was estimated: estimate again")
                return
            self._estimated(est)

        self._start("Estimating F", lambda progress, cancel: ep.estimate_pair(
            px1, px2, kinds, ransac=ransac, threshold=thr, progress=progress, cancel=cancel), done)

    def _estimated(self, est) -> None:
        self.estimate, self.stale = est, False
        self.status = np.where(est.inliers, INLIER, OUTLIER).astype(np.int8)
        self.resid = np.asarray(est.residuals, float)
        s = est.summary()
        self.f_label.setText(self._f_text(s))
        self.redraw()
        self.status_changed.emit()
        self.ctx.info(f"F estimated: {s['n_inliers']}/{s['n']} inliers, RMS {s['rms_px']:.3g} px")

    @staticmethod
    def _f_text(s: dict) -> str:
        sv = s["singular_values"]
        gap = sv[s["rank"]] / sv[0] if len(sv) > s["rank"] else 0.0
        eps = []
        for i in (1, 2):
            pts = s[f"epipoles{i}"]
            eps.append(", ".join(f"({u:.1f}, {v:.1f})" for u, v in pts) if pts else "at infinity")
        it = f" after {s['iterations']} RANSAC iterations" if s["iterations"] else ""
        return (f"<b>F {s['shape'][0]}×{s['shape'][1]}</b> ({s['pair']}), rank {s['rank']}"
                f" (σ<sub>{s['rank'] + 1}</sub>/σ<sub>1</sub> = {gap:.1e})<br>"
                f"<b>{s['n_inliers']} / {s['n']} inliers</b>{it}<br>"
                f"epipolar distance: <b>RMS {s['rms_px']:.3f} px</b>, median "
                f"{s['median_px']:.3f} px, max {s['max_px']:.3f} px (inliers)<br>"
                f"image 1 RMS {s['rms_image1_px']:.3f} px · image 2 RMS {s['rms_image2_px']:.3f} px<br>"
                f"epipoles in image 1: {eps[0]}<br>epipoles in image 2: {eps[1]}<br>"
                f"σ = " + ", ".join(f"{x:.3g}" for x in sv))

    # --- calibration ---------------------------------------------------------------------------
    def _show_calibration(self, text: str, refused: bool = False) -> None:
        colour = "#ff7a6e" if refused else "#e8eaee"
        self.cal_label.setText(f"<span style='color:{colour}'>{text}</span>")
        plain = re.sub(r"\s+", " ", re.sub(r"<[^>]+>", " ", text)).strip()
        self.ctx.info(plain if not refused else "refused: " + plain)

    def _need_f(self) -> bool:
        if self.estimate is None:
            self._show_calibration("estimate F first", refused=True)
            return False
        return True

    def _vs_truth(self, key: str, value: float, ref: str | None = None) -> str:
        t = ((self.truth or {}).get(ref or "para") or {}).get(key)
        if t is None:
            return f"{key} = {value:.2f} px"
        return (f"{key} = {value:.2f} px (true {t:.2f}: {value - t:+.2f} px, "
                f"{100 * (value - t) / t:+.1f} %)")

    def _para_recovered(self, intr: ep.ParaIntrinsics, how: str) -> None:
        self.para = intr
        self.pr.setValue(intr.r)
        self.px0.setValue(intr.x0)
        self.py0.setValue(intr.y0)
        self._show_calibration(f"<b>Para intrinsics from {how}</b><br>"
                               + "<br>".join(self._vs_truth(k, getattr(intr, k))
                                             for k in ("r", "x0", "y0")))
        self._draw_calibration()

    def calibrate_from_homography(self) -> None:
        ps = self.para_side()
        other = self.kinds()[1 if ps == 1 else 0] if ps else None
        if ps is None or other not in ("persp", "affine"):
            self._show_calibration("the plane homography needs a para-catadioptric view and a "
                                   "perspective or affine view", refused=True)
            return
        plane = self.plane_box.currentData()
        sel = self.planes == plane
        if self.estimate is not None and not self.stale and len(self.status) == len(sel):
            sel &= self.status != OUTLIER
        p_para = self.pairs[sel][:, (0, 1) if ps == 1 else (2, 3)]
        p_other = self.pairs[sel][:, (2, 3) if ps == 1 else (0, 1)]
        try:
            H = ep.estimate_homography(p_para, p_other, "sturm4")
            intr = ep.para_from_homography(H)
        except ep.EpipolarError as e:
            self._show_calibration(f"plane {plane}: {e}", refused=True)
            return
        self._para_recovered(intr, f"the homography of plane {plane} ({int(sel.sum())} pairs)")

    def calibrate_from_centre(self) -> None:
        ps = self.para_side()
        if ps is None:
            self._show_calibration("no para-catadioptric view in this pair", refused=True)
            return
        if not self._need_f():
            return
        F = self.estimate.fundamental.F
        try:
            intr = ep.para_from_fundamental_and_centre(F, "left" if ps == 1 else "right",
                                                       self.cx0.value(), self.cy0.value())
        except ep.EpipolarError as e:
            self._show_calibration(str(e), refused=True)
            return
        self._para_recovered(intr, f"F and the centre ({self.cx0.value():.1f}, {self.cy0.value():.1f})")

    def calibrate_from_one_f(self) -> None:
        ps = self.para_side()
        if ps is None:
            self._show_calibration("no para-catadioptric view in this pair", refused=True)
            return
        if not self._need_f():
            return
        try:
            intr = ep.calibrate_para(fundamentals=[(self.estimate.fundamental.F,
                                                    "left" if ps == 1 else "right")])
        except ep.EpipolarError as e:
            self._show_calibration(str(e), refused=True)
            return
        self._para_recovered(intr, "F")

    def transfer_focal(self) -> None:
        k1, k2 = self.kinds()
        if {k1, k2} != {"para", "persp"}:
            self._show_calibration("the calibration transfer needs a para-catadioptric and a "
                                   "perspective view", refused=True)
            return
        if not self._need_f():
            return
        intr = ep.ParaIntrinsics(self.pr.value(), self.px0.value(), self.py0.value())
        Kk = np.array([[1.0, 0.0, self.kcx.value()], [0.0, 1.0, self.kcy.value()], [0.0, 0.0, 1.0]])
        try:
            f = ep.focal_from_para(self.estimate.fundamental.F, intr, Kk,
                                   para_side="left" if k1 == "para" else "right")
        except ep.EpipolarError as e:
            self._show_calibration(str(e), refused=True)
            return
        self._show_calibration(f"<b>Perspective focal from the para camera</b> (r {intr.r:.2f}, "
                               f"centre ({intr.x0:.2f}, {intr.y0:.2f}))<br>"
                               + self._vs_truth("f", f, "persp"))

    # --- drawing -------------------------------------------------------------------------------
    def _update_titles(self) -> None:
        for side in (1, 2):
            p = self.paths[side - 1]
            size = self.view.image_size(side)
            name = Path(p).name if p else "no image"
            dims = f" · {size[0]}×{size[1]}" if size else ""
            self.view.set_title(side, f"Image {side}: {name}{dims} · "
                                      f"{KIND_LABEL[self.kinds()[side - 1]]}")

    def _update_spec(self) -> None:
        try:
            s = self.pair_spec()
        except ep.EpipolarError as e:
            self.spec_label.setText(f"<span style='color:#ff7a6e'>{e}</span>")
            self.estimate_btn.setEnabled(False)
            return
        dof = f", {s.dof} dof" if s.dof is not None else ""
        self.spec_label.setText(
            f"F {s.shape[0]}×{s.shape[1]} ({LIFT_NAME[s.lift1]} · {LIFT_NAME[s.lift2]}), rank "
            f"{s.rank}{dof}, ≥ {s.min_n} pairs — {s.source}")
        self.estimate_btn.setEnabled(self.job is None)

    def _kinds_changed(self) -> None:
        self.estimate, self.stale, self.para = None, False, None
        self.status = np.zeros(len(self.pairs), np.int8)
        self.resid = np.full(len(self.pairs), np.nan)
        self.f_label.setText("No F yet.")
        self._update_spec()
        self._update_titles()
        ps = self.para_side()
        for w in (self.homog_btn, self.centre_btn, self.one_f_btn, self.plane_box, self.cx0, self.cy0):
            w.setEnabled(ps is not None)
        self.focal_btn.setEnabled(set(self.kinds()) == {"para", "persp"})
        self.redraw()

    def _colours(self) -> np.ndarray:
        return np.array([STATUS_COLOURS[int(s)] for s in self.status], np.uint8).reshape(-1, 3)

    def redraw(self) -> None:
        self.view.set_correspondences(self.pairs[:, :2], self.pairs[:, 2:], self._colours())
        n, bad = len(self.pairs), int((self.status == OUTLIER).sum())
        planes = sorted(set(int(p) for p in self.planes if p >= 0))
        self.count_label.setText(f"{n} pairs" + (f" · {bad} outliers" if bad else "")
                                 + (f" · {len(planes)} planes" if planes else "")
                                 + (" · changed since F" if self.stale else ""))
        keep = self.plane_box.currentData()
        self.plane_box.blockSignals(True)
        self.plane_box.clear()
        for p in planes:
            self.plane_box.addItem(f"plane {p} ({int((self.planes == p).sum())} pairs)", p)
        i = self.plane_box.findData(keep)
        self.plane_box.setCurrentIndex(i if i >= 0 else 0)
        self.plane_box.blockSignals(False)
        self._draw_epipolar()
        self._draw_calibration()

    def _draw_calibration(self) -> None:
        for s in (1, 2):
            self.view.clear_layer(s, "calibration")
        ps = self.para_side()
        if ps is None:
            return
        rim = ((self.truth or {}).get("para") or {})
        if "rim_px" in rim:
            self.view.set_circle(ps, "calibration", (rim["x0"], rim["y0"]), rim["rim_px"],
                                 rgb=(150, 150, 160), dashed=False)
        if self.para is not None:
            self.view.set_circle(ps, "calibration", (self.para.x0, self.para.y0), self.para.r)

    def _draw_epipolar(self) -> None:
        for s in (1, 2):
            self.view.set_curves(s, [])
            self.view.set_epipoles(s, np.zeros((0, 2)))
        self.view.set_query(None)
        if self.estimate is None:
            return
        fund = self.estimate.fundamental
        for s in (1, 2):
            self.view.set_epipoles(s, ep.epipoles(fund, s))
        sel = self.view.selected
        if self.query is not None:
            side, u, v = self.query
            self.view.set_query(side, (u, v))
            self._draw_curve_of(side, u, v)
        elif sel is not None and 0 <= sel < len(self.pairs):
            self._draw_curve_of(1, *self.pairs[sel, :2])
            self._draw_curve_of(2, *self.pairs[sel, 2:])

    def _draw_curve_of(self, side: int, u: float, v: float):
        """Draw the epipolar curve of pixel (u, v) of image ``side`` in the other image."""
        other = 2 if side == 1 else 1
        size = self.view.image_size(other)
        if size is None or self.estimate is None:
            return None
        curve = ep.epipolar_curve(self.estimate.fundamental, (u, v), source=side, image_size=size)
        polylines = curve.polylines
        rim = (self.truth or {}).get("para") or {}
        if other == self.para_side() and "rim_px" in rim:
            polylines = clip_to_disc(polylines, (rim["x0"], rim["y0"]), rim["rim_px"])
        self.view.set_curves(other, polylines, curve.kind)
        return curve

    # --- interaction ---------------------------------------------------------------------------
    def _set_pending(self, pending) -> None:
        self.pending = pending
        if pending is None:
            self.view.set_pending(None)
        else:
            self.view.set_pending(pending[0], pending[1:])

    def _image_clicked(self, side: int, u: float, v: float) -> None:
        if self.edit_radio.isChecked():
            if self.pending is None or self.pending[0] == side:
                self._set_pending((side, u, v))
                self.pick_label.setText(f"pair started in image {side} at ({u:.1f}, {v:.1f}): "
                                        f"now click its match in image {3 - side}")
                return
            s0, u0, v0 = self.pending
            (a, b), (c, d) = ((u0, v0), (u, v)) if s0 == 1 else ((u, v), (u0, v0))
            self.add_pair(a, b, c, d)
            self.pick_label.setText(f"pair {len(self.pairs) - 1} added: ({a:.1f}, {b:.1f}) ↔ "
                                    f"({c:.1f}, {d:.1f})")
            return
        self.show_curve(side, u, v)

    def show_curve(self, side: int, u: float, v: float):
        """Explore: draw the epipolar curve of (u, v) in image ``side`` in the other image."""
        if self.estimate is None:
            self.pick_label.setText("estimate F first: then a click draws its epipolar curve")
            return None
        self.query = (side, u, v)
        self.view.select(None)
        self._draw_epipolar()
        kind = ep.epipolar_curve(self.estimate.fundamental, (u, v), source=side).kind
        name = {"line": "line", "circle": "circle", "conic": "conic",
                "line_pair": "line pair (forward and backward lines)"}[kind]
        self.pick_label.setText(f"({u:.1f}, {v:.1f}) in image {side}: its epipolar {name} is "
                                f"drawn in image {3 - side}")
        return kind

    def _pair_selected(self, index: int) -> None:
        self.query = None
        self._draw_epipolar()
        if 0 <= index < len(self.pairs):
            r = self.resid[index]
            res = f", epipolar distance {r:.3f} px" if np.isfinite(r) else ""
            st = {UNKNOWN: "", INLIER: " (inlier)", OUTLIER: " (outlier)"}[int(self.status[index])]
            pl = f", plane {self.planes[index]}" if self.planes[index] >= 0 else ""
            a = self.pairs[index]
            self.pick_label.setText(f"pair {index}{st}: ({a[0]:.1f}, {a[1]:.1f}) ↔ "
                                    f"({a[2]:.1f}, {a[3]:.1f}){pl}{res}")

    def _point_moved(self, side: int, index: int, u: float, v: float) -> None:
        if 0 <= index < len(self.pairs):
            self.move_point(side, index, u, v)

    # --- session -------------------------------------------------------------------------------
    def badge(self) -> str:
        if self.estimate is not None:
            s = self.estimate.summary()
            return f"F {s['shape'][0]}×{s['shape'][1]} · RMS {s['rms_px']:.2f} px"
        return f"{len(self.pairs)} pairs" if len(self.pairs) else "no pair yet"

    def gui_state(self) -> dict:
        if self.paths == [None, None]:
            return {}
        return {"images": self.paths, "kinds": list(self.kinds()),
                "pairs": self.pairs.round(4).tolist(), "planes": self.planes.tolist(),
                "ransac": self.ransac_box.isChecked(), "threshold": self.threshold.value()}

    def restore_gui_state(self, d: dict) -> None:
        try:
            self.set_kinds(*d["kinds"])
            pairs = np.asarray(d.get("pairs", []), float).reshape(-1, 4)
            planes = np.asarray(d.get("planes", [-1] * len(pairs)), int).reshape(-1)
        except (KeyError, TypeError, ValueError):
            return
        for side, p in zip((1, 2), d.get("images", [])):
            if p and Path(p).is_file():
                self.load_image(side, p)
        self.ransac_box.setChecked(bool(d.get("ransac", True)))
        self.threshold.setValue(float(d.get("threshold", 1.5)))
        self.undo_stack.clear()
        self.pairs, self.planes = pairs, planes if len(planes) == len(pairs) else np.full(len(pairs), -1)
        self.status, self.resid = np.zeros(len(pairs), np.int8), np.full(len(pairs), np.nan)
        self.redraw()

    def _session_reset(self) -> None:
        """A different session: forget the pair (restore_gui_state brings a saved one back)."""
        if self.job is not None:
            self.job.cancel()
        self.undo_stack.clear()
        self.paths, self.images, self.truth = [None, None], [None, None], None
        self.pairs, self.planes = np.zeros((0, 4)), np.zeros(0, int)
        self.status, self.resid = np.zeros(0, np.int8), np.zeros(0)
        self.estimate, self.stale, self.para, self.query = None, False, None, None
        self._set_pending(None)
        self.view.set_images(None, None)
        self.f_label.setText("No F yet.")
        self.cal_label.setText("")
        self.redraw()
        self.show_empty(self.empty_label.text(), "Open the demo pair", self.open_demo_pair)
