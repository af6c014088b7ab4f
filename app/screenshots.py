"""Screenshots of the welcome page and of every pipeline step with the demo loaded:
``python -m app.screenshots OUTDIR [--welcome-only]``, or with a folder of images
instead of the demo: ``--folder DIR --target chessboard:8x6:1``.

Runs the real window (under Xvfb on a headless machine:
``xvfb-run -a -s "-screen 0 1920x1080x24" python -m app.screenshots docs/screenshots``),
drives the demo through the pipeline — detect, review, calibrate, compare, choose,
look around, export — and saves one PNG per step, grabbed from the screen so that
the OpenGL 3D view is in the picture.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PySide6.QtCore import QEventLoop, QTimer
from PySide6.QtWidgets import QApplication


def settle(ms: int = 300) -> None:
    """Let Qt process events for ``ms`` milliseconds (paints, queued signals)."""
    loop = QEventLoop()
    QTimer.singleShot(ms, loop.quit)
    loop.exec()


def wait_jobs(win, timeout_s: float = 600.0) -> bool:
    """Process events until no job runs; False on timeout."""
    t0 = time.monotonic()
    settle(50)
    while win.runner.busy() or win.page["perspective"].presenter.renderer.busy():
        if time.monotonic() - t0 > timeout_s:
            return False
        settle(100)
    settle(200)
    return True


def grab(win, path: Path) -> None:
    settle(400)
    screen = win.screen() or QApplication.primaryScreen()
    pm = screen.grabWindow(win.winId()) if QApplication.platformName() == "xcb" else win.grab()
    if pm.isNull() or pm.width() < 10:
        pm = win.grab()
    pm.save(str(path))
    print(f"saved {path}")


def detect(win) -> None:
    win.page["images"].detect()
    wait_jobs(win)
    win.go_to("images")


def review(win) -> None:
    """Reject the last image, move a point of the third and look at it in the loupe."""
    page = win.page["review"]
    win.go_to("review")
    ms = win.state.matches
    ids = [im.image_id for im in ms.accepted()]
    if len(ids) > 4:
        page.show_image(ids[-1])
        page.reject_image()
    if ids:
        page.show_image(ids[min(2, len(ids) - 1)])
        im = ms[page.presenter.current]
        k = min(5, len(im) - 1)
        u, v = im.pixels[k]
        page.move_point(k, u + 0.4, v - 0.3)
        page.view.select_point(k)
        page.loupe.look_at(u + 0.4, v - 0.3)
        page._update_info()


def chain(win) -> None:
    """Calibrate the generic central model; show the last grid added by pose chaining."""
    page = win.page["chaining"]
    win.go_to("chaining")
    if page.showing_content() and page.run_control.run_btn.isEnabled():
        page.run()
        wait_jobs(win)
        cal = page.presenter.calibration()
        adds = [s.index for s in cal.steps if s.action == "add"] if cal is not None else []
        if adds:
            page.set_step(adds[-1])


def compare(win) -> None:
    """Compare the default models and use the recommended one."""
    page = win.page["comparison"]
    win.go_to("comparison")
    if page.showing_content() and page.run_control.run_btn.isEnabled():
        page.set_models(tuple(dict.fromkeys(page.selected_models() + ("spline-central",))))
        page.run()
        wait_jobs(win)
    st = win.state
    pick = (st.comparison.recommended if st.comparison is not None else None) or st.chosen_calibration()[0]
    if pick:
        page.table.select_name(pick)
        page.choose(pick)


#: (file name, tab of the diagnostics step), saved after the comparison
DIAGNOSTICS = (("diagnostics-intrinsics", 0), ("diagnostics-per-image-errors", 1),
               ("diagnostics-residual-map", 2), ("diagnostics-coverage", 3),
               ("diagnostics-uncertainty-difference", 4), ("diagnostics-3d-view", 5))


def diagnostics(win, out: Path) -> list[Path]:
    """Every tab of the diagnostics step on the model in use; the maps against another
    calibrated model (the generic one when there is one)."""
    page = win.page["diagnostics"]
    win.go_to("diagnostics")
    if not page.showing_content():
        return []
    names = page.presenter.model_names()
    shown = page.presenter.calibration()[0]
    others = [n for n in names if n != shown]
    if others:
        pick = next((n for n in others if n.startswith("generic")), others[0])
        page.other.setCurrentIndex(page.other.findData(pick))
    page.compute_maps()
    wait_jobs(win)
    shots = []
    for name, tab in DIAGNOSTICS:
        page.tabs.setCurrentIndex(tab)
        shots.append(out / f"{name}.png")
        grab(win, shots[-1])
    if "spline-central" in names and len(names) > 1:    # the smooth model's map
        page.model.setCurrentIndex(page.model.findData("spline-central"))
        vs = shown if shown != "spline-central" else next(n for n in names if n != shown)
        page.other.setCurrentIndex(page.other.findData(vs))
        page.compute_maps()
        wait_jobs(win)
        page.tabs.setCurrentIndex(4)
        shots.append(out / "diagnostics-uncertainty-spline.png")
        grab(win, shots[-1])
        page.model.setCurrentIndex(page.model.findData(shown))
    generic = next((n for n in names if n.startswith("generic")), None)
    if generic is not None:   # a generic model's summary and its ray bundle, board-centred
        page.model.setCurrentIndex(page.model.findData(generic))
        for name, tab in (("diagnostics-intrinsics-generic", 0), ("diagnostics-3d-view-generic", 5)):
            page.centred.setCurrentIndex(page.centred.findData("board"))
            page.tabs.setCurrentIndex(tab)
            shots.append(out / f"{name}.png")
            grab(win, shots[-1])
        page.centred.setCurrentIndex(0)
        page.model.setCurrentIndex(page.model.findData(shown))
    return shots + review_extras(win, out)


def review_extras(win, out: Path) -> list[Path]:
    """Review with the undistorted preview and then its coverage tab, the images' coverage."""
    review = win.page["review"]
    win.go_to("review")
    review.undistort.setChecked(True)
    wait_jobs(win)
    t0 = time.monotonic()
    while review.presenter.previewer.busy() and time.monotonic() - t0 < 120:
        settle(100)
    shots = [out / "review-undistorted-preview.png"]
    grab(win, shots[-1])
    review.center.setCurrentWidget(review.coverage)
    shots.append(out / "review-coverage.png")
    grab(win, shots[-1])
    review.center.setCurrentIndex(0)
    review.undistort.setChecked(False)
    return shots


def look_around(win) -> None:
    page = win.page["perspective"]
    win.go_to("perspective")
    if page.showing_content():
        page.set_angles(fov=100, yaw=25, pitch=-10)
        wait_jobs(win)


def export(win) -> None:
    page = win.page["export"]
    win.go_to("export")
    if page.showing_content():
        page.folder.setText(tempfile.mkdtemp(prefix="raycal-export-"))
        page.export()
        wait_jobs(win)


def mixed_pair(win) -> None:
    """The demo pair: estimate F, self-calibrate the para camera from the first plane's
    homography, then show an inlier's epipolar circle through its match."""
    mixed = win.page["mixed"]
    win.go_to("mixed")
    if not mixed.open_demo_pair():
        return
    mixed.estimate_f()
    t0 = time.monotonic()
    while mixed.busy() and time.monotonic() - t0 < 300:
        settle(100)
    if mixed.estimate is not None:
        mixed.calibrate_from_homography()
        inliers = [k for k, ok in enumerate(mixed.estimate.inliers) if ok]
        if inliers:
            u, v = mixed.pairs[inliers[len(inliers) // 2], 2:]
            mixed.show_curve(2, float(u), float(v))


def radial_selfcal(win) -> None:
    """The simulated fisheye's two plane views self-calibrated: circles with their RANSAC
    inliers, the centre-search map, K's singular values and the radius profile."""
    page = win.page["radial"]
    win.go_to("radial")
    page.presenter.load_demo()
    page.presenter.run()
    wait_jobs(win)


def structure_from_motion(win) -> None:
    """The simulated pinhole + fisheye room corner: SIFT matches filtered by the epipolar
    constraint, one match added by hand and one rejected, both bundle adjustments; subsets
    A (back wall) and B (side wall) chosen by rectangles in the pinhole image and measured."""
    page = win.page["sfm"]
    win.go_to("sfm")
    p, ed = page.presenter, page.editor
    p.load_demo()
    wait_jobs(win)
    p.match()
    wait_jobs(win)
    if not p.pairs:
        return
    from app.steps.sfm.demo import POSES
    X = np.array([[1.5, -2.5, 14.0]])                  # a point of the back wall: its true pixels
    (ua, va), = p.views[0].model.project(X)
    (ub, vb), = p.views[1].model.project((X - POSES[1][1]) @ POSES[1][0])
    p.add_match(ua, va, ub, vb)
    p.set_outliers([3], True)
    page.ba_combo.setCurrentText("both")
    p.reconstruct()
    wait_jobs(win)
    for key, rect in (("A", (160, 130, 500, 350)), ("B", (0, 40, 120, 440))):
        ed.select_rect(*rect)
        page.subset_btn[key].click()
    ed.set_selection([len(p.matches()) - 1])
    page.measure()
    page.tabs.setCurrentIndex(0)


def sfm_extras(win, out: Path) -> list[Path]:
    """The Structure-from-motion step's other tabs: the degeneracy report, the measures."""
    page = win.page["sfm"]
    shots = []
    for name, tab in (("structure-from-motion-report", 1), ("structure-from-motion-measure", 2)):
        page.tabs.setCurrentIndex(tab)
        shots.append(out / f"{name}.png")
        grab(win, shots[-1])
    page.tabs.setCurrentIndex(0)
    return shots


#: (file name, what to do before the screenshot), in pipeline order
def flow_selfcal(win) -> None:
    """The simulated flow curves of two rotations and a translation over the textured room:
    a closed curve of rotation 1 selected and fitted by an ellipse, then self-calibrated:
    the cones in 3D."""
    page = win.page["flowcal"]
    win.go_to("flowcal")
    p = page.presenter
    p.load_demo()
    closed = [i for i, c in enumerate(p.flows["rot1"].curves) if c.closed]
    k = closed[len(closed) // 2] if closed else 0
    page.editor.select(k, 3)
    p.refit("rot1", k, "ellipse")
    p.solve()
    wait_jobs(win)
    page.editor.select(k, 3)


def flow_difference(win, out: Path) -> list[Path]:
    """The Self-calibration step's comparison tab: a chessboard calibration (pinhole model,
    0.1 px noise) of the demo's simulated camera against the self-calibrated model; then
    its report."""
    from app.steps.flowcal.demo import demo_flows
    from core.calib.compare import calibrate
    from core.sim import observe_sparse, planar_grid, random_poses

    page = win.page["flowcal"]
    if page.presenter.model() is None:
        return []
    cam, _ = demo_flows()
    ids, pts = planar_grid(9, 6, 25.0)
    R, t = random_poses(cam, pts, 8, seed=1)
    scene = observe_sparse(cam, ids, pts, R, t, noise_px=0.1, seed=2, target="chessboard:9x6:25mm")
    win.state.set_calibration("pinhole", calibrate(scene.matches, "pinhole", image_size=cam.image_size))
    shots = []
    for name, tab in (("flow-selfcal-vs-grid", 1), ("flow-selfcal-report", 2)):
        page.tabs.setCurrentIndex(tab)
        shots.append(out / f"{name}.png")
        grab(win, shots[-1])
    page.tabs.setCurrentIndex(0)
    return shots


#: (file name, what to do before the screenshot), in pipeline order
SHOTS = (("images-and-target", detect), ("detection-review", review), ("pose-chaining", chain),
         ("model-comparison", compare), ("perspective-views", look_around), ("export", export),
         ("mixed-cameras", mixed_pair), ("radial-selfcal", radial_selfcal),
         ("flow-selfcal", flow_selfcal), ("structure-from-motion", structure_from_motion))
#: the shots that need no earlier step (``--only``), and the page each one shows
STANDALONE = {"mixed-cameras": "mixed", "radial-selfcal": "radial", "flow-selfcal": "flowcal",
              "structure-from-motion": "sfm"}


def welcome(win, out: Path) -> Path:
    """The welcome page, with two recent sessions (saved empty ones) in its list."""
    from app import paths

    folder = Path(tempfile.mkdtemp(prefix="raycal-recent-"))
    for name in ("rig-calibration", "fisheye-lab"):
        win.state.new(title=name)
        paths.add_recent(str(win.state.save(folder / f"{name}.raycal")))
    win.state.new()
    win.show_welcome()
    shot = out / "00-welcome.png"
    grab(win, shot)
    return shot


def drive(win, out: Path, demo_key: str | None = None, folder: str | None = None,
          target: str | None = None, only: list[str] | None = None) -> list[Path]:
    """Take the screenshots (of the demo, or of the images of ``folder`` with the
    ``target`` spec); returns the PNG paths in pipeline order, then the diagnostics
    step's (one per tab, not numbered). ``only``: just these STANDALONE shots, numbered
    as in the full run."""
    if folder is not None:
        win.open_image_folder(folder)
        win.page["images"].presenter.set_target(target)
        win.page["images"].refresh_from_state()
    else:
        win.open_demo(demo_key)
    shots, extra = [], []
    number = 0
    for name, action in SHOTS:
        page = STANDALONE.get(name)
        if page is not None and page not in win.page:
            continue
        number += 1
        if only and name not in only:
            continue
        action(win)
        shots.append(out / f"{number:02d}-{name}.png")
        grab(win, shots[-1])
        if name == "model-comparison":
            extra += diagnostics(win, out)
        if name == "flow-selfcal":
            extra += flow_difference(win, out)
        if name == "structure-from-motion":
            extra += sfm_extras(win, out)
    return shots + extra


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m app.screenshots")
    ap.add_argument("outdir")
    ap.add_argument("--demo", default=None, help="demo set key (default: the first)")
    ap.add_argument("--welcome-only", action="store_true", help="only the welcome page")
    ap.add_argument("--folder", help="a folder of images instead of the demo (with --target)")
    ap.add_argument("--target", help="the folder's target spec, e.g. chessboard:8x6:1")
    ap.add_argument("--only", action="append", choices=sorted(STANDALONE),
                    help="only this step's screenshot (repeatable; no welcome page)")
    args = ap.parse_args(argv)
    if (args.folder is None) != (args.target is None):
        ap.error("--folder and --target go together")
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("RAYCAL_HOME", tempfile.mkdtemp(prefix="raycal-home-"))
    app = QApplication.instance() or QApplication(sys.argv)
    from app.main_window import MainWindow, load_style

    load_style(app)
    win = MainWindow(interactive=False)
    win.resize(1600, 1000)
    win.move(0, 0)
    win.show()
    settle(500)
    if not args.only:
        welcome(win, out)
    if not args.welcome_only:
        drive(win, out, args.demo, args.folder, args.target, args.only)
    win.state.mark_dirty()
    win.state._mark_clean()
    win.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
