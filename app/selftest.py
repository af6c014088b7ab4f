"""``raycal --self-test``: check an installed Raycal end to end in a few seconds.

Each check prints one line (``ok`` or ``FAIL`` with the reason); the exit code is 0
when all pass, else 1 and the last line names the failing check. The window is
opened offscreen and the settings folder is a temporary one, so the user's recent
sessions and recovery copy are never touched.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BOARD = "chessboard:9x6:30mm"


def check_installation(ctx: dict) -> str:
    """Where the running package was imported from (an install, a bundle or the source)."""
    import app
    import resources

    where = Path(app.__file__).resolve().parent.parent
    return (f"raycal {app.__version__} imported from {where} (resources in "
            f"{Path(resources.__file__).resolve().parent}), Python {sys.version.split()[0]}")


def check_resources(ctx: dict) -> str:
    """The style sheet, every icon and every demo set with its images are on disk."""
    import json

    import resources
    from app import demo
    from app.main_window import STEP_ICONS

    names = ["style.qss", "demo/README.md", "demo/demo.json", "demo/mixed/pair.json",
             "icons/raycal.svg"] + [f"icons/{n}.svg" for n in STEP_ICONS.values()]
    missing = [n for n in names if not resources.path(*n.split("/")).is_file()]
    listed = json.loads(resources.path("demo", "demo.json").read_text("utf-8"))["sets"]
    found = {s["key"]: len(demo.demo_images(s)) for s in demo.demo_sets()}
    missing += [f"demo/{s['folder']}/" for s in listed if not found.get(s["key"])]
    if missing:
        raise FileNotFoundError(f"missing from {resources.path()}: {', '.join(missing)}")
    return f"{len(names)} files, {len(found)} demo sets ({sum(found.values())} images)"


def check_window(ctx: dict) -> str:
    """The main window opens offscreen with its icons, the welcome page and the demo."""
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow, load_style

    qapp = QApplication.instance() or QApplication([sys.argv[0]])
    load_style(qapp)
    win = MainWindow(interactive=False, autosave_ms=3_600_000)
    ctx["window"] = win
    win.show_welcome()
    win.show()
    qapp.processEvents()
    blank = [k for k in range(win.sidebar.count())
             if win.sidebar.item(k).icon().pixmap(26, 26).isNull()]
    if blank:
        raise RuntimeError(f"{len(blank)} step icons do not render (is Qt's SVG plugin there?)")
    if not win.welcome.isVisible():
        raise RuntimeError("the welcome page is not shown")
    if not win.open_demo():
        raise RuntimeError(f"the demo does not open: {win.messages[-1][1] if win.messages else ''}")
    qapp.processEvents()
    return (f"{qapp.platformName()} platform, {len(win.pages)} steps, demo with "
            f"{len(win.state.image_paths)} images, style sheet {len(qapp.styleSheet())} chars")


def _fully_seen(cam, points: np.ndarray, R: np.ndarray, t: np.ndarray, margin: float = 40) -> int:
    """The first pose (R (K, 3, 3), t (K, 3)) whose board points (N, 3) all image at
    least ``margin`` px inside the image."""
    w, h = cam.image_size
    for k in range(len(R)):
        pix = cam.project(points @ R[k].T + t[k])
        if (np.isfinite(pix).all() and (pix >= margin).all()
                and (pix[:, 0] < w - margin).all() and (pix[:, 1] < h - margin).all()):
            return k
    raise RuntimeError("no simulated view sees the whole board")


def check_calibration(ctx: dict) -> str:
    """A simulated fisheye, noise-free: the fitted model reprojects to < 0.05 px."""
    from core.calib.compare import calibrate
    from core.sim import make_camera, observe_sparse, random_poses
    from core.targets import parse_target

    cam = make_camera("fisheye", image_size=(640, 480), seed=3)
    board = parse_target(BOARD)
    R, t = random_poses(cam, board.points, 8, seed=7)
    scene = observe_sparse(cam, board.ids, board.points, R, t, target=BOARD)
    cal = calibrate(scene.matches, "fisheye", image_size=(640, 480))
    res = np.concatenate([r[np.isfinite(r).all(axis=1)] for r in cal.residuals_px.values()])
    rms = float(np.sqrt((res ** 2).sum(axis=1).mean()))
    if not rms < 0.05:
        raise ArithmeticError(f"reprojection RMS {rms:.3g} px on noise-free data")
    k = _fully_seen(cam, board.points, R, t)
    ctx.update(camera=cam, model=cal.model, board=board, R=R[k], t=t[k])
    return f"fisheye model from {len(R)} views, RMS {rms:.2g} px"


def check_perspective(ctx: dict) -> str:
    """A perspective view of a rendered board through the fitted model is a true pinhole
    image: the corners found in it lie where that pinhole camera sees the board (< 0.5 px)."""
    import cv2

    from core.sim.render import render_board
    from core.synth.perspective import PinholeView, undistort_image

    cam, model, board = ctx["camera"], ctx["model"], ctx["board"]
    image, corners, _ids = render_board(cam, ctx["R"], ctx["t"], board, blur_sigma=0.6)
    view = PinholeView.make((640, 480), fov=100, look_at=tuple(np.nanmean(corners, axis=0)),
                            model=model)
    out = undistort_image(model, image, view, interpolation="bicubic")
    found, pts = cv2.findChessboardCornersSB(out, board.pattern_size)
    if not found:
        raise RuntimeError("the board is not found in the perspective view")
    x = (board.points @ ctx["R"].T + ctx["t"]) @ np.asarray(view.R)  # view frame
    truth = np.column_stack([view.fx * x[:, 0] / x[:, 2] + view.cx,
                             view.fy * x[:, 1] / x[:, 2] + view.cy])
    cols, rows = board.pattern_size
    grid = pts.reshape(rows, cols, 2)  # the finder may start at any corner of the board
    err = min(float(np.sqrt(((grid[::a, ::b].reshape(-1, 2) - truth) ** 2).sum(axis=1).mean()))
              for a in (1, -1) for b in (1, -1))
    if not err < 0.5:
        raise ArithmeticError(f"the view is not the pinhole image: corners off by {err:.2f} px RMS")
    return f"{out.shape[1]}x{out.shape[0]} view, board corners where a pinhole sees them ({err:.2f} px RMS)"


CHECKS = (("installation", check_installation), ("resources", check_resources),
          ("main window", check_window), ("simulated calibration", check_calibration),
          ("perspective view", check_perspective))


def _close(ctx: dict) -> None:
    win = ctx.get("window")
    if win is not None:
        win.state.new()  # nothing unsaved: closing asks nothing
        win.close()


def run(out=print) -> int:
    """Run every check in order, stopping at the first failure; 0 when all pass, else 1."""
    home = tempfile.TemporaryDirectory(prefix="raycal-selftest-")
    saved = {k: os.environ.get(k) for k in ("QT_QPA_PLATFORM", "RAYCAL_HOME")}
    os.environ.update(QT_QPA_PLATFORM="offscreen", RAYCAL_HOME=home.name)
    ctx: dict = {}
    t0 = time.perf_counter()
    try:
        for name, check in CHECKS:
            t = time.perf_counter()
            try:
                detail = check(ctx)
            except Exception as e:  # noqa: BLE001 - the self-test reports any failure
                out(f"FAIL {name}: {type(e).__name__}: {e}")
                out(f"self-test failed: {name}")
                return 1
            out(f"ok   {name}: {detail} [{time.perf_counter() - t:.1f} s]")
    finally:
        _close(ctx)
        home.cleanup()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    out(f"self-test passed: {len(CHECKS)} checks in {time.perf_counter() - t0:.1f} s")
    return 0
