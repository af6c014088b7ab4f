"""The workbench main window: the pipeline steps in a sidebar, sessions, undo, jobs.

    win = MainWindow()                 # empty session, the steps shown
    win.open_demo()                    # or win.open_session("S.raycal")
    win.start()                        # or what a start opens: recovery, session, welcome page
    win.show()

The welcome page (:mod:`app.welcome`) takes the steps' place until a session is
started from it (any ``state.reset``: the demo, a folder of images, imported
matches, a session, a recent one); File → Welcome page shows it again.

Steps, in the order of the work: Images & target → Detection review → Pose
chaining → Model comparison → Perspective views → Export. The title shows the
session name and ``*`` while there are unsaved changes; unsaved work is copied to a
recovery file every ``autosave_ms`` and offered back after a crash. Messages for
the user go through :meth:`error` / :meth:`info` (``messages`` keeps them all, so a
test can read them; ``interactive=False`` shows no dialog boxes).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from PySide6.QtCore import QSize, QTimer
from PySide6.QtGui import QAction, QCloseEvent, QIcon, QKeySequence, QUndoGroup
from PySide6.QtWidgets import (QApplication, QFileDialog, QHBoxLayout, QLabel, QListWidget,
                               QListWidgetItem, QMainWindow, QMessageBox, QProgressBar,
                               QPushButton, QStackedWidget, QWidget)

import resources
from app import demo, paths
from app.images import ImageCache
from app.jobs import JobRunner
from app.state import SessionState
from app.steps.base import Context
from app.steps.chaining import ChainingPage
from app.steps.comparison import ComparisonPage
from app.steps.diagnostics import DiagnosticsPage
from app.steps.export import ExportPage
from app.steps.flowcal import FlowcalPage
from app.steps.images import ImagesPage
from app.steps.mixed import MixedPage
from app.steps.perspective import PerspectivePage
from app.steps.radial import RadialPage
from app.steps.review import ReviewPage
from app.steps.sfm.view import SfmPage
from app.welcome import WelcomePage
from core.io.session import SessionError

STEP_ICONS = {"images": "images", "review": "review", "chaining": "chain",
              "comparison": "compare", "perspective": "perspective", "export": "export",
              "mixed": "mixed", "radial": "radial", "diagnostics": "diagnostics",
              "flowcal": "flowcal", "sfm": "sfm"}


def load_style(app: QApplication) -> None:
    qss = resources.path("style.qss")
    if qss.is_file():
        app.setStyleSheet(qss.read_text("utf-8"))


def unique_keys(keys) -> list[QKeySequence]:
    """``keys`` without repeats (in order), and without empty sequences."""
    out: list[QKeySequence] = []
    for k in keys:
        if not k.isEmpty() and k not in out:
            out.append(k)
    return out


class MainWindow(QMainWindow):
    def __init__(self, interactive: bool = True, autosave_ms: int = 60_000):
        super().__init__()
        self.interactive = interactive
        self.messages: list[tuple[str, str]] = []
        self.state = SessionState(self)
        self.runner = JobRunner(self)
        self.cache = ImageCache()
        self.resize(1500, 940)
        self.setWindowIcon(QIcon(str(resources.path("icons", "raycal.svg"))))
        ctx = Context(self.state, self.runner, self.info, self.error, self.go_to)
        self.pages = [ImagesPage(ctx, self.cache), ReviewPage(ctx, self.cache), ChainingPage(ctx),
                      ComparisonPage(ctx, self.cache), DiagnosticsPage(ctx),
                      RadialPage(ctx), FlowcalPage(ctx), SfmPage(ctx),
                      PerspectivePage(ctx, self.cache), ExportPage(ctx, self.cache), MixedPage(ctx)]
        self.page = {p.key: p for p in self.pages}
        self.page["diagnostics"].presenter.open_image.connect(self.page["review"].show_image)

        central = QWidget()
        lay = QHBoxLayout(central)
        lay.setContentsMargins(0, 0, 0, 0)
        lay.setSpacing(0)
        self.sidebar = QListWidget()
        self.sidebar.setObjectName("sidebar")
        self.sidebar.setFixedWidth(230)
        self.sidebar.setIconSize(QSize(26, 26))
        self.stack = QStackedWidget()
        for k, p in enumerate(self.pages):
            icon = QIcon(str(resources.path("icons", f"{STEP_ICONS[p.key]}.svg")))
            item = QListWidgetItem(icon, "")
            item.setSizeHint(QSize(220, 58))
            self.sidebar.addItem(item)
            self.stack.addWidget(p)
            p.status_changed.connect(self.update_sidebar)
        lay.addWidget(self.sidebar)
        lay.addWidget(self.stack, 1)
        self.welcome = WelcomePage()
        self._connect_welcome()
        self.screens = QStackedWidget()
        self.screens.addWidget(central)
        self.screens.addWidget(self.welcome)
        self.setCentralWidget(self.screens)
        self.workbench = central
        self.sidebar.currentRowChanged.connect(self._step_selected)

        self._build_menus()
        self._build_statusbar()
        self.state.dirty_changed.connect(lambda _d: self.update_title())
        self.state.path_changed.connect(lambda _p: self.update_title())
        for sig in (self.state.reset, self.state.calibrations_changed, self.state.chosen_changed):
            sig.connect(self.update_sidebar)
        self.state.matches_changed.connect(lambda _i: self.update_sidebar())
        self.state.reset.connect(self._restore_gui_state)
        self.state.reset.connect(self.show_workbench)
        self.runner.started.connect(self._job_started)
        self.runner.ended.connect(self._job_ended)
        self.autosave_timer = QTimer(self)
        self.autosave_timer.setInterval(autosave_ms)
        self.autosave_timer.timeout.connect(self.autosave)
        self.autosave_timer.start()
        self.sidebar.setCurrentRow(0)
        self.update_title()
        self.update_sidebar()

    # --- menus and status bar -----------------------------------------------------------------
    def _build_menus(self) -> None:
        mb = self.menuBar()
        f = mb.addMenu("&File")
        self.act_new = f.addAction("&New session", self.new_session, QKeySequence.StandardKey.New)
        self.act_open = f.addAction("&Open session…", self.open_dialog, QKeySequence.StandardKey.Open)
        self.recent_menu = f.addMenu("Open &recent")
        self.act_welcome = f.addAction("&Welcome page", self.show_welcome)
        self.demo_menu = f.addMenu("Open &demo")
        for s in demo.demo_sets():
            self.demo_menu.addAction(s["title"], lambda k=s["key"]: self.open_demo(k))
        self.act_import = f.addAction("&Import matches…", self.import_matches_dialog)
        f.addSeparator()
        self.act_add = f.addAction("Add &images…", lambda: self.page["images"].add_files_dialog())
        self.act_folder = f.addAction("Add images from &folder…",
                                      lambda: self.page["images"].open_folder_dialog())
        f.addSeparator()
        self.act_save = f.addAction("&Save", self.save, QKeySequence.StandardKey.Save)
        self.act_save_as = f.addAction("Save &as…", self.save_as_dialog, QKeySequence.StandardKey.SaveAs)
        f.addSeparator()
        f.addAction("&Quit", self.close, QKeySequence.StandardKey.Quit)
        self.recent_menu.aboutToShow.connect(self._fill_recent)

        e = mb.addMenu("&Edit")
        # Undo/Redo act on the visible step's stack: the session's match edits, or a
        # step's own (the mixed-camera pairs)
        self.undo_group = QUndoGroup(self)
        self.undo_group.addStack(self.state.undo_stack)
        for p in self.pages:
            stack = getattr(p, "undo_stack", None)
            if stack is not None:
                self.undo_group.addStack(stack)
        self.undo_group.setActiveStack(self.state.undo_stack)
        self.act_undo = self.undo_group.createUndoAction(self, "&Undo")
        self.act_undo.setShortcut(QKeySequence.StandardKey.Undo)
        self.act_redo = self.undo_group.createRedoAction(self, "&Redo")
        # the platform's Redo keys plus Ctrl+Shift+Z, each once: the X11 scheme's Redo already
        # is Ctrl+Shift+Z, and a sequence registered twice is an ambiguous shortcut (no redo)
        self.act_redo.setShortcuts(unique_keys(QKeySequence.keyBindings(QKeySequence.StandardKey.Redo)
                                               + [QKeySequence("Ctrl+Shift+Z")]))
        e.addAction(self.act_undo)
        e.addAction(self.act_redo)

        v = mb.addMenu("&Steps")
        for k, p in enumerate(self.pages):          # Ctrl+1 … Ctrl+9, Ctrl+0 for the tenth
            act = QAction(f"&{(k + 1) % 10} {p.title}" if k < 10 else p.title, self)
            if k < 10:
                act.setShortcut(QKeySequence(f"Ctrl+{(k + 1) % 10}"))
            act.triggered.connect(lambda _c=False, key=p.key: self.go_to(key))
            v.addAction(act)

        h = mb.addMenu("&Help")
        h.addAction("&About Raycal", self._about)

    def _build_statusbar(self) -> None:
        sb = self.statusBar()
        self.status_label = QLabel()
        sb.addWidget(self.status_label, 1)
        self.job_label = QLabel()
        self.job_bar = QProgressBar()
        self.job_bar.setFixedWidth(220)
        self.job_cancel = QPushButton("Cancel")
        self.job_cancel.clicked.connect(self.runner.cancel_all)
        for w in (self.job_label, self.job_bar, self.job_cancel):
            sb.addPermanentWidget(w)
            w.hide()

    def _job_started(self, job) -> None:
        self.job_label.setText(job.name + "…")
        self.job_bar.setRange(0, 0)
        job.signals.progress.connect(self._job_progress)
        for w in (self.job_label, self.job_bar, self.job_cancel):
            w.show()

    def _job_progress(self, done: int, total: int, message: str) -> None:
        if total > 0:
            self.job_bar.setRange(0, total)
            self.job_bar.setValue(done)

    def _job_ended(self, job) -> None:
        if not self.runner.busy():
            for w in (self.job_label, self.job_bar, self.job_cancel):
                w.hide()
        if job.state == "failed":
            self.status_label.setText(f"{job.name} failed: {job.error}")

    def _fill_recent(self) -> None:
        self.recent_menu.clear()
        notes: list[str] = []
        items = paths.recent_sessions(notes)
        for n in notes:
            self.info(n)
        if not items:
            a = self.recent_menu.addAction("(no recent sessions)")
            a.setEnabled(False)
        for p in items:
            self.recent_menu.addAction(p, lambda q=p: self.open_recent(q))

    def _about(self) -> None:
        QMessageBox.about(self, "About Raycal",
                          "<b>Raycal</b> — calibrate any camera with generic imaging models: "
                          "one ray per pixel, central, axial or non-central, and their "
                          "parametric special cases.")

    # --- messages ---------------------------------------------------------------------------------
    def info(self, text: str) -> None:
        self.messages.append(("info", text))
        self.status_label.setText(text)

    def error(self, text: str) -> None:
        self.messages.append(("error", text))
        self.status_label.setText(text)
        if self.interactive:
            QMessageBox.warning(self, "Raycal", text)

    def ask(self, title: str, text: str, buttons, default):
        """A question box; in non-interactive mode the ``default`` answer."""
        if not self.interactive:
            return default
        return QMessageBox.question(self, title, text, buttons, default)

    # --- steps ----------------------------------------------------------------------------------
    def go_to(self, key: str) -> None:
        self.sidebar.setCurrentRow([p.key for p in self.pages].index(key))

    def current_step(self) -> str:
        return self.pages[self.stack.currentIndex()].key

    def _step_selected(self, row: int) -> None:
        if row >= 0:
            self.stack.setCurrentIndex(row)
            page = self.pages[row]
            self.undo_group.setActiveStack(getattr(page, "undo_stack", None) or self.state.undo_stack)
            if page.key == "perspective":
                page.request()

    def update_sidebar(self) -> None:
        for k, p in enumerate(self.pages):
            badge = p.badge()
            self.sidebar.item(k).setText(f"{k + 1}. {p.title}" + (f"\n{badge}" if badge else ""))

    def update_title(self) -> None:
        self.setWindowTitle(f"{self.state.title}[*] — Raycal")
        self.setWindowModified(self.state.dirty)

    # --- sessions --------------------------------------------------------------------------------
    def _collect_gui_state(self) -> None:
        gui = {"step": self.current_step()}
        for p in self.pages:
            d = p.gui_state()
            if d:
                gui[p.key] = d
        self.state.settings["gui"] = gui

    def _restore_gui_state(self) -> None:
        gui = self.state.settings.get("gui") or {}
        for p in self.pages:
            if isinstance(gui.get(p.key), dict):
                p.restore_gui_state(gui[p.key])
        if gui.get("step") in self.page:
            self.go_to(gui["step"])
        self.update_sidebar()

    def maybe_save(self) -> bool:
        """Offer to save unsaved changes; False when the user cancels."""
        if not self.state.dirty:
            return True
        B = QMessageBox.StandardButton
        ans = self.ask("Unsaved changes", f"Save the changes to {self.state.title}?",
                       B.Save | B.Discard | B.Cancel, B.Discard)
        if ans == B.Cancel:
            return False
        if ans == B.Save:
            return self.save()
        return True

    def new_session(self) -> None:
        if self.maybe_save():
            self.state.new()
            paths.clear_recovery()
            self.go_to("images")

    def open_demo(self, key: str | None = None) -> bool:
        if not self.maybe_save():
            return False
        try:
            s = demo.open_demo(self.state, key)
        except (FileNotFoundError, KeyError) as e:
            self.error(str(e).strip("'\""))
            return False
        self.go_to("images")
        self.info(f"demo opened: {s['title']} — press Detect to find the {s['target']} target")
        return True

    # --- welcome page ------------------------------------------------------------------------------
    def _connect_welcome(self) -> None:
        w = self.welcome
        w.demo_requested.connect(self.open_demo)
        w.folder_requested.connect(self.open_folder_dialog)
        w.import_requested.connect(self.import_matches_dialog)
        w.session_requested.connect(self.open_dialog)
        w.recent_requested.connect(self.open_recent)
        w.new_requested.connect(self.new_session)

    def show_welcome(self, notes: list[str] | None = None) -> None:
        """The welcome page in place of the steps (re-read recent sessions, ``notes`` shown)."""
        self.welcome.refresh(notes)
        self.screens.setCurrentWidget(self.welcome)

    def show_workbench(self) -> None:
        self.screens.setCurrentWidget(self.workbench)

    def welcome_shown(self) -> bool:
        return self.screens.currentWidget() is self.welcome

    def open_recent(self, path: str) -> bool:
        """Open a recent session; one that cannot be opened is dropped from the list."""
        if not self.maybe_save():
            return False
        if self.open_session(path, ask=False):
            return True
        paths.remove_recent(path)
        note = f"dropped {path} from the recent sessions: it cannot be opened"
        self.info(note)
        if self.welcome_shown():
            self.welcome.refresh([note])
        return False

    def open_folder_dialog(self) -> None:
        d = QFileDialog.getExistingDirectory(self, "Open a folder of images")
        if d:
            self.open_image_folder(d)

    def open_image_folder(self, folder: str) -> bool:
        """A new session on the images of ``folder``, at the Images & target step."""
        if not self.maybe_save():
            return False
        self.state.new(title=Path(folder).name or "untitled")
        self.go_to("images")
        n = self.page["images"].add_paths([folder])
        if not n:
            self.error(f"no images found in {folder}")
        return bool(n)

    def import_matches_dialog(self) -> None:
        f, _ = QFileDialog.getOpenFileName(self, "Import matches", "",
                                           "Correspondences (*.csv);;All files (*)")
        if f:
            self.import_matches(f)

    def import_matches(self, csv: str) -> bool:
        """A new session on the matches of correspondences CSV ``csv`` (image,u,v,X,Y,Z[,point_id])."""
        from app.cli import UserError
        from app.commands.import_matches import read_matches

        try:
            ms, note = read_matches(csv)
        except UserError as e:
            self.error(f"cannot import the matches: {e}")
            return False
        if not self.maybe_save():
            return False
        self.state.new(title=Path(csv).stem)
        self.state.set_matches(ms)
        self.go_to("review")
        self.info(f"imported {ms.n_observations()} observations in {len(ms)} images from "
                  f"{Path(csv).name}" + (f"; {note}" if note else ""))
        return True

    def open_dialog(self) -> None:
        d = QFileDialog.getExistingDirectory(self, "Open a session (a NAME.raycal folder)")
        if d:
            self.open_session(d)

    def open_session(self, path: str, ask: bool = True) -> bool:
        if ask and not self.maybe_save():
            return False
        try:
            notes = self.state.load(path)
        except SessionError as e:
            self.error(f"cannot open the session: {e}")
            return False
        paths.add_recent(self.state.path)
        for n in notes:
            self.error(n)
        self.info(f"opened {self.state.path}")
        return True

    def save(self) -> bool:
        if not self.state.path:
            return self.save_as_dialog()
        return self.save_to(self.state.path)

    def save_as_dialog(self) -> bool:
        path, _ = QFileDialog.getSaveFileName(self, "Save session as", self.state.title + ".raycal",
                                              "Raycal session (*.raycal)")
        return self.save_to(path) if path else False

    def save_to(self, path: str) -> bool:
        self._collect_gui_state()
        try:
            folder = self.state.save(path)
        except SessionError as e:
            self.error(f"cannot save: {e}")
            return False
        paths.add_recent(str(folder))
        paths.clear_recovery()
        self.info(f"saved {folder}")
        return True

    # --- autosave and recovery ------------------------------------------------------------------
    def autosave(self) -> bool:
        """Copy unsaved work to the recovery file (never touches the session itself)."""
        if not self.state.dirty:
            return False
        self._collect_gui_state()
        try:
            self.state.write_copy(paths.recovery_session())
            paths.write_recovery_note(self.state.path, self.state.title)
        except (SessionError, OSError) as e:
            self.status_label.setText(f"autosave failed: {e}")
            return False
        return True

    def offer_recovery(self) -> bool:
        """After a crash: offer the recovery copy; True when it was loaded."""
        note = paths.recovery_note()
        if note is None:
            return False
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(note.get("time", 0)))
        B = QMessageBox.StandardButton
        ans = self.ask("Recover unsaved work?",
                       f"Raycal did not close normally. Unsaved changes to {note.get('title')} "
                       f"from {when} were kept. Recover them?", B.Yes | B.No, B.Yes)
        if ans != B.Yes:
            paths.clear_recovery()
            return False
        try:
            self.state.load(paths.recovery_session())
        except SessionError as e:
            self.error(f"the recovery copy cannot be read: {e}")
            paths.clear_recovery()
            return False
        self.state.title = note.get("title") or "recovered"
        self.state.path = note.get("session")
        self.state.mark_dirty()
        self.update_title()
        self.info("recovered the unsaved work; save it to keep it")
        return True

    def start(self, session: str | None = None, demo_key: str | None = None) -> str:
        """What a start opens: the recovery copy after a crash, else ``session``, else demo
        set ``demo_key`` ("" the default set), else (or when that fails) the welcome page.
        Returns "recovery", "session", "demo" or "welcome"."""
        if self.offer_recovery():
            return "recovery"
        if session:
            if self.open_session(session, ask=False):
                return "session"
            self.show_welcome([f"the session {session} could not be opened"])
            return "welcome"
        if demo_key is not None and self.open_demo(demo_key or None):
            return "demo"
        self.show_welcome()
        return "welcome"

    def closeEvent(self, ev: QCloseEvent) -> None:  # noqa: N802
        if not self.maybe_save():
            ev.ignore()
            return
        self.runner.cancel_all()
        self.runner.wait(10_000)
        self.autosave_timer.stop()
        paths.clear_recovery()
        self.page["chaining"].view3d.close_view()
        self.page["flowcal"].view3d.close_view()
        ev.accept()


def launch(session: str | None = None, demo_key: str | None = None) -> int:
    """Run the workbench (what it opens on: :meth:`MainWindow.start`)."""
    app = QApplication.instance() or QApplication(sys.argv)
    app.setApplicationName("Raycal")
    app.setOrganizationName("Raycal")
    load_style(app)
    win = MainWindow()
    win.show()
    win.start(session, demo_key)
    return app.exec()
