"""Presenter of the Self-calibration step (flow curves, docs/algorithms.md §8): state,
core calls, background jobs, undoable edits. No widgets.

    p = FlowcalPresenter(ctx)
    p.load_demo()                                 # simulated hop chains, 2 rotations + 1 translation
    p.add_sequence(paths, "rotation")             # or image sequences, one per motion
    p.compute()                                   # background: dense matches → flow curves
    p.delete_curve("rot1", 3); p.move_centre("rot1", u, v); …   # each an undoable edit
    p.solve()                                     # background: self_calibrate_flow → the model

State: ``sequences`` ([Sequence]), ``flows`` (name → MotionFlow), ``image_size`` (w, h),
``result`` (the solver's FlowSelfCalibration, None before a solve, after a refusal and
after a reopen), ``report`` / ``refused`` / ``ambiguity`` (the last solve's text, whether
it was refused, "rotation" / "affine" / None), ``stale`` (curves edited since that
solve). The step's state, the last solve's outcome included, lives in the session under
``settings["flowcal"]`` (saved with it, restored on ``state.reset``); the model becomes
calibration :data:`MODEL_NAME`, the session's model in use. Signals: ``changed``;
the jobs' are those of ``control`` (:class:`app.job_control.JobControl`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoCommand, QUndoStack

from app.images import image_files
from app.job_control import JobControl
from app.steps.flowcal import saved
from app.steps.flowcal.geometry import motion_cones, ray_angle_map
from app.steps.flowcal.saved import Malformed, Sequence
from core.calib import Calibration
from core.errors import RaycalError
from core.selfcal import flow_edits as fe
from core.selfcal.flow_advice import motion_advice
from core.selfcal.flow_curves import MOTION_KINDS, MotionFlow

MODEL_NAME = "selfcal-flow"
SCENE_CONES = 7   # cones drawn in 3D besides the selected one
SETTINGS_KEY = "flowcal"


class FlowEdit(QUndoCommand):
    """One edit of one motion's flow: the MotionFlow before and after (frozen objects)."""

    def __init__(self, presenter: "FlowcalPresenter", name: str, before, after, text: str):
        super().__init__(text)
        self.presenter, self.name, self.before, self.after = presenter, name, before, after

    def redo(self) -> None:
        self.presenter._put(self.name, self.after)

    def undo(self) -> None:
        self.presenter._put(self.name, self.before)


def read_gray(path: str) -> np.ndarray:
    """(H, W) uint8 of an image file; OSError with the path if it cannot be read."""
    import cv2
    im = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if im is None:
        raise OSError(f"cannot read image {path}")
    return im


def expand_paths(paths) -> list[str]:
    """Files as given, folders as their image files (sorted by name)."""
    out: list[str] = []
    for p in paths:
        out += image_files(p) if Path(p).is_dir() else [str(p)]
    return out


class FlowcalPresenter(QObject):
    changed = Signal()

    def __init__(self, ctx, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        self.undo_stack = QUndoStack(self)
        self.control = JobControl(ctx.runner, self)
        self.control.finished.connect(self._job_done)
        self.control.failed.connect(lambda m: self.ctx.error(f"self-calibration failed: {m}"))
        self._clear()
        ctx.state.reset.connect(self.restore)

    def _clear(self) -> None:
        self.sequences: list[Sequence] = []
        self.flows: dict[str, MotionFlow] = {}
        self.frames: dict[str, np.ndarray] = {}
        self.image_size: tuple[int, int] | None = None
        self.result = None
        self.report, self.refused, self.stale = "", False, False
        self.ambiguity: str | None = None
        self.source = ""
        self.undo_stack.clear()

    @property
    def job(self):
        return self.control.job

    # --- input ------------------------------------------------------------------------
    def load_demo(self) -> None:
        from app.steps.flowcal.demo import DEMO_SIZE, demo_flows, demo_frame
        cam, flows = demo_flows()
        self._clear()
        self.image_size = DEMO_SIZE
        self.sequences = [Sequence(f.name, f.kind) for f in flows]
        self.flows = {f.name: f for f in flows}
        frame = demo_frame(cam)
        self.frames = {f.name: frame for f in flows}
        self.source = "simulated pinhole: exact flow curves of 2 rotations (axes 20° apart) and a translation"
        self._store()

    def add_sequence(self, paths, kind: str, name: str | None = None) -> str | None:
        """A sequence of ≥ 2 images of one motion (files or folders); its name, or None
        (the reason through ``ctx.error``) when refused."""
        try:
            files = expand_paths(paths)
            if kind not in MOTION_KINDS:
                raise ValueError(f"unknown motion {kind!r}; known: {', '.join(MOTION_KINDS)}")
            if len(files) < 2:
                raise ValueError(f"a sequence needs at least 2 images, got {len(files)}")
            gone = [f for f in files if not Path(f).is_file()]
            if gone:
                raise ValueError(f"no such image: {gone[0]}")
            first = read_gray(files[0])
            size = (first.shape[1], first.shape[0])
            if self.image_size is not None and size != self.image_size:
                raise ValueError(f"{files[0]} is {size[0]}×{size[1]} px, the other sequences "
                                 f"{self.image_size[0]}×{self.image_size[1]}: one camera only")
        except (OSError, ValueError) as e:
            self.ctx.error(f"sequence not added: {e}")
            return None
        name = name or self._new_name(kind)
        self.sequences.append(Sequence(name, kind, tuple(files)))
        self.frames[name], self.image_size = first, size
        self.source = f"{len(self.sequences)} image sequences"
        self._store()
        return name

    def _new_name(self, kind: str) -> str:
        stem = "rot" if kind == "rotation" else "tr"
        names = {s.name for s in self.sequences}
        return next(f"{stem}{k}" for k in range(1, len(names) + 2) if f"{stem}{k}" not in names)

    def remove_sequence(self, name: str) -> None:
        self.sequences = [s for s in self.sequences if s.name != name]
        self.flows.pop(name, None)
        self.frames.pop(name, None)
        if not self.sequences:
            self.image_size = None
        self.undo_stack.clear()
        self._store()

    def has_input(self) -> bool:
        return bool(self.sequences)

    def sequence(self, name: str) -> Sequence:
        return next(s for s in self.sequences if s.name == name)

    def frame(self, name: str) -> np.ndarray | None:
        """The first frame of a sequence (None: simulated, or its file is gone)."""
        s = self.sequence(name)
        if name not in self.frames and s.paths:
            try:
                self.frames[name] = read_gray(s.paths[0])
            except OSError:
                return None
        return self.frames.get(name)

    # --- work -------------------------------------------------------------------------
    def to_compute(self) -> list[Sequence]:
        """The sequences of images whose flow curves Compute makes: those without, and with
        exactly 4 translations (and no two rotations) a translation's whose flows are not
        kept (a reopened session keeps the curves only; the traced path needs the flows)."""
        kinds = [s.kind for s in self.sequences]
        four = kinds.count("translation") == 4 and kinds.count("rotation") < 2
        return [s for s in self.sequences if s.paths and (
            s.name not in self.flows or (four and s.kind == "translation" and self.flows[s.name].tracing is None))]

    def compute(self) -> None:
        """Dense matches → flow curves, in the background, for :meth:`to_compute`."""
        todo = self.to_compute()
        if not todo or self.job is not None:
            return

        def work(progress, cancel):
            from core.selfcal.flow import motion_flows
            seqs = []
            for k, s in enumerate(todo):
                progress(k, len(todo), f"{s.name}: reading {len(s.paths)} images")
                seqs.append(([read_gray(p) for p in s.paths], s.kind, s.name))
            flows = motion_flows(seqs, progress=progress, cancel=cancel)   # rotations seeded at each other's centre
            return "flows", {s.name: f for s, f in zip(todo, flows)}
        self.control.start("Computing flow curves", work)

    def solve(self) -> None:
        """The self-calibration of all flows, in the background."""
        if not self.flows or self.job is not None:
            return
        motions, size = [self.flows[s.name] for s in self.sequences if s.name in self.flows], self.image_size

        def work(progress, cancel):
            from core.selfcal import self_calibrate_flow
            try:
                return "solved", self_calibrate_flow(motions, size, progress=progress, cancel=cancel)
            except RaycalError as e:
                return "refused", str(e).strip().splitlines()[0]
            except np.linalg.LinAlgError as e:      # a numerically degenerate set of curves
                return "refused", f"the solver failed on these flow curves ({e})"
        self.control.start("Self-calibrating from flow curves", work)

    def cancel(self) -> None:
        self.control.cancel()

    def _job_done(self, out) -> None:
        what, value = out
        if what == "flows":
            self.flows.update(value)
            self._store()
            return
        if what == "refused":
            self.result, self.report, self.refused, self.ambiguity = None, f"Refused: {value}", True, None
            self.stale = False
            self.ctx.error(f"self-calibration refused: {value}")
            self._store()
            return
        self.result, self.refused, self.stale, self.ambiguity = value, False, False, value.ambiguity
        self.report = report_text(value)
        if value.model is not None:
            self._hand_over(value)
        else:
            self.ctx.info("translations only: the rays are known up to an affine transform, "
                          "no model to use")
        self._store()

    def solved(self) -> bool:
        """A solve gave rays (this session or a reopened one), refused ones aside."""
        return self.ambiguity is not None

    def _hand_over(self, res) -> None:
        """The model becomes calibration MODEL_NAME, the session's model in use."""
        cal = Calibration(model=res.model, frame="camera", image_ids=(), R=np.zeros((0, 3, 3)),
                          t=np.zeros((0, 3)), residuals_px={}, ray_point={}, outliers={},
                          warnings=tuple(res.warnings))
        st = self.ctx.state
        st.set_calibration(MODEL_NAME, cal)
        st.choose(MODEL_NAME)
        self.ctx.info(f"{MODEL_NAME}: the self-calibrated model is the model in use")

    # --- edits (each one undoable) -------------------------------------------------------
    def _edit(self, name: str, text: str, fn, *args) -> bool:
        before = self.flows.get(name)
        if before is None or self.job is not None:
            return False
        try:
            after = fn(before, *args)
        except fe.FlowEditError as e:
            self.ctx.error(str(e))
            return False
        self.undo_stack.push(FlowEdit(self, name, before, after, f"{text} ({name})"))
        return True

    def _put(self, name: str, flow: MotionFlow) -> None:
        self.flows[name] = flow
        self.stale = self.solved()
        self._store()

    def delete_curve(self, name, i):
        return self._edit(name, "Delete curve", fe.delete_curve, i)

    def split_curve(self, name, i, at):
        return self._edit(name, "Split curve", fe.split_curve, i, at)

    def merge_curves(self, name, i, j):
        return self._edit(name, "Merge curves", fe.merge_curves, i, j)

    def redraw_curve(self, name, i, points):
        return self._edit(name, "Redraw curve", fe.redraw_curve, i, points)

    def move_centre(self, name, u, v):
        return self._edit(name, "Move centre pixel", fe.move_centre, (u, v))

    def set_closed(self, name, i, closed, hop_count=None):
        return self._edit(name, "Mark closed" if closed else "Mark open", fe.set_closed, i,
                          closed, hop_count)

    def refit(self, name, i, form=None):
        return self._edit(name, "Re-fit curve", fe.refit, i, form)

    # --- derived display data --------------------------------------------------------------
    def thetas(self) -> list[tuple[str, float | None, int]]:
        """(rotation name, Θ per hop in degrees or None, closed hop chains) per rotation."""
        out = []
        for s in self.sequences:
            f = self.flows.get(s.name)
            if f is not None and f.kind == "rotation":
                n = sum(1 for c in f.curves if c.closed and c.hops and c.hop_count)
                out.append((s.name, None if f.theta is None else float(np.degrees(f.theta)), n))
        return out

    def advice(self):
        """Whether the computed flows, exactly 4 translations and no two rotations, suit the
        traced 4-translation construction, predicted from the FOEs before the solve
        (:func:`core.selfcal.flow_advice.motion_advice`: a CycleAdvice), or None."""
        flows = [self.flows[s.name] for s in self.sequences if s.name in self.flows]
        return motion_advice(flows, self.image_size) if self.image_size else None

    def grid_calibration(self):
        """(name, Calibration) of a central calibration of the same camera (same image size)
        other than this step's: the one in use if it qualifies; (None, None) if none."""
        st = self.ctx.state
        names = ([st.chosen] if st.chosen else []) + sorted(st.calibrations)
        for n in names:
            c = st.calibrations.get(n)
            if (n != MODEL_NAME and c is not None and c.kind == "central" and self.image_size
                    and tuple(c.model.image_size) == tuple(self.image_size)):
                return n, c
        return None, None

    def model(self):
        """The self-calibrated model: the last solve's (None if affine only), else the
        session's MODEL_NAME, or None."""
        if self.result is not None:
            return self.result.model
        cal = self.ctx.state.calibrations.get(MODEL_NAME)
        return None if cal is None else cal.model

    def difference_map(self):
        """(grid calibration name, RayAngleMap) against the self-calibrated model, or None."""
        name, cal = self.grid_calibration()
        model = self.model()
        if model is None or cal is None:
            return None
        m = ray_angle_map(model, cal.model)
        return None if m is None else (name, m)

    def cone_scene(self, selected: str | None = None, curve: int = -1) -> dict | None:
        """The 3D view's scene (widgets.view3d.Scene keywords) of motion ``selected``'s flow
        curves seen through the model, unit rays: the rims of SCENE_CONES curves spread over
        the half-angles (a rotation's cones with its axis, a translation's planes) and curve
        ``curve`` highlighted with its rays and its half-angle; None without a model or flow."""
        model = self.model()
        f = self.flows.get(selected) if selected else None
        if model is None or f is None:
            return None
        ax, cones = motion_cones(model, f)
        grids, labels, highlight, frustum = [], [], set(), None
        for k in _spread(cones, curve):
            c = cones[k]
            label = ""
            if k == curve:
                highlight.add(len(grids))
                frustum = (np.zeros((len(c.rim), 3)), c.rim)
                label = f"{c.half_angle_deg:.1f}°" if f.kind == "rotation" else f"curve {k}"
            grids.append(c.rim)
            labels.append(label)
        rotation = f.kind == "rotation" and ax is not None
        look = ax if rotation else np.mean(np.vstack(grids), axis=0) if grids else np.array([0, 0, 1.0])
        look = look / np.linalg.norm(look)
        side = np.cross(look, [0.0, 1.0, 0.0] if abs(look[1]) < 0.9 else [1.0, 0.0, 0.0])
        side /= np.linalg.norm(side)
        focal = 0.5 * look
        camera = (focal + 4.0 * side - 1.0 * look, focal, look)
        return {"grids": grids, "labels": labels, "highlight": highlight, "center": np.zeros(3),
                "axis": (np.zeros(3), ax) if rotation else None, "frustum": frustum,
                "camera": camera}

    # --- session ---------------------------------------------------------------------------
    def _store(self) -> None:
        st = self.ctx.state
        solve = (saved.Solve(self.report, self.refused, self.stale, self.ambiguity)
                 if self.report else None)
        st.settings[SETTINGS_KEY] = saved.step_dict(self.image_size, self.sequences, self.flows, solve)
        st.mark_dirty()
        self.changed.emit()

    def restore(self) -> None:
        """The step's state from the session's settings (after a load or a new session)."""
        d = self.ctx.state.settings.get(SETTINGS_KEY)
        self._clear()
        if d is not None:
            try:
                self.image_size, self.sequences, self.flows = saved.read_step(d)
                solve = saved.read_solve(d)
                if solve is not None:
                    self.report, self.refused = solve.report, solve.refused
                    self.stale, self.ambiguity = solve.stale, solve.ambiguity
                self.source = f"{len(self.sequences)} sequences from the session"
            except Malformed as e:
                self.ctx.error(f"the self-calibration step was not restored: {e}")
                self._clear()
        self.changed.emit()


def _spread(cones, keep: int, n: int = SCENE_CONES) -> list[int]:
    """Indices of up to ``n`` cones spread evenly over the half-angles, and ``keep``."""
    ok = [k for k, c in enumerate(cones) if c is not None]
    ok.sort(key=lambda k: cones[k].half_angle_deg)
    pick = {ok[i] for i in np.linspace(0, len(ok) - 1, min(n, len(ok))).astype(int)} if ok else set()
    if 0 <= keep < len(cones) and cones[keep] is not None:
        pick.add(keep)
    return sorted(pick)


def _lines(d: dict, prefix: str = "") -> list[str]:
    """``key: value`` lines of a report dict, nested dicts flattened, numbers to 5 digits."""
    out = []
    for k, v in d.items():
        if isinstance(v, dict):
            out += _lines(v, f"{prefix}{k}.")
        elif isinstance(v, float):
            out.append(f"{prefix}{k}: {v:.5g}")
        elif not isinstance(v, (list, tuple, np.ndarray)):
            out.append(f"{prefix}{k}: {v}")
    return out


def report_text(res) -> str:
    """The solver's report as lines of text (a dict's items, or its own text), then its
    warnings."""
    rep = res.report()
    lines = _lines(rep) if isinstance(rep, dict) else [str(rep)]
    return "\n".join(lines + [f"⚠ {w}" for w in res.warnings])
