"""Screenshots of every pipeline step with the demo loaded: ``python -m app.screenshots OUTDIR``.

Runs the real window (under Xvfb on a headless machine:
``xvfb-run -a -s "-screen 0 1600x1000x24" python -m app.screenshots docs/screenshots``),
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


def drive(win, out: Path, demo_key: str | None = None) -> list[Path]:
    """Take the screenshots; returns the PNG paths in pipeline order."""
    shots = []

    def shot(name):
        p = out / f"{len(shots) + 1:02d}-{name}.png"
        grab(win, p)
        shots.append(p)

    win.open_demo(demo_key)
    images = win.page["images"]
    images.detect()
    wait_jobs(win)
    win.go_to("images")
    shot("images-and-target")

    review = win.page["review"]
    win.go_to("review")
    ms = win.state.matches
    ids = [im.image_id for im in ms.accepted()]
    if len(ids) > 4:
        review.show_image(ids[-1])
        review.reject_image()
    if ids:
        review.show_image(ids[min(2, len(ids) - 1)])
        im = ms[review.presenter.current]
        k = min(5, len(im) - 1)
        u, v = im.pixels[k]
        review.move_point(k, u + 0.4, v - 0.3)
        review.view.select_point(k)
        review.loupe.look_at(u + 0.4, v - 0.3)
        review._update_info()
    shot("detection-review")

    chain = win.page["chaining"]
    win.go_to("chaining")
    if chain.showing_content() and chain.run_control.run_btn.isEnabled():
        chain.run()
        wait_jobs(win)
        cal = chain.presenter.calibration()
        adds = [s.index for s in cal.steps if s.action == "add"] if cal is not None else []
        if adds:
            chain.set_step(adds[-1])  # the last grid added by pose chaining
    shot("pose-chaining")

    cmp_page = win.page["comparison"]
    win.go_to("comparison")
    if cmp_page.showing_content() and cmp_page.run_control.run_btn.isEnabled():
        cmp_page.run()
        wait_jobs(win)
    st = win.state
    pick = (st.comparison.recommended if st.comparison is not None else None) or st.chosen_calibration()[0]
    if pick:
        cmp_page.table.select_name(pick)
        cmp_page.choose(pick)
    shot("model-comparison")

    persp = win.page["perspective"]
    win.go_to("perspective")
    if persp.showing_content():
        persp.set_angles(fov=100, yaw=25, pitch=-10)
        wait_jobs(win)
    shot("perspective-views")

    exp = win.page["export"]
    win.go_to("export")
    if exp.showing_content():
        exp.folder.setText(tempfile.mkdtemp(prefix="raycal-export-"))
        exp.export()
        wait_jobs(win)
    shot("export")

    mixed = win.page.get("mixed")
    if mixed is not None:
        win.go_to("mixed")
        if mixed.open_demo_pair():
            mixed.estimate_f()
            t0 = time.monotonic()
            while mixed.busy() and time.monotonic() - t0 < 300:
                settle(100)
            if mixed.estimate is not None:
                # the para self-calibration from the first plane's homography, then an
                # inlier's epipolar circle through its match in the para image
                mixed.calibrate_from_homography()
                inliers = [k for k, ok in enumerate(mixed.estimate.inliers) if ok]
                if inliers:
                    u, v = mixed.pairs[inliers[len(inliers) // 2], 2:]
                    mixed.show_curve(2, float(u), float(v))
        shot("mixed-cameras")
    return shots


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m app.screenshots")
    ap.add_argument("outdir")
    ap.add_argument("--demo", default=None, help="demo set key (default: the first)")
    args = ap.parse_args(argv)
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
    drive(win, out, args.demo)
    win.state.mark_dirty()
    win.state._mark_clean()
    win.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
