"""GUI latency: launch → window shown with the demo, and slider move → new perspective view painted.

    python benchmarks/gui_latency.py [--launches 3] [--moves 8]

Launch is timed from starting a fresh Python process until the main window, with
the bundled demo loaded, has been painted (the child reports it), so interpreter
start and imports count. The slider latency is timed in one process on the ROS
fisheye demo (detected and calibrated first): ``setValue`` on the yaw slider until
the view widget has painted the new image — for the parametric fisheye model (one
render) and the generic central model (first the full-size view from a map refined only
where it jumps and at the edge, INTERACTIVE_TOL = 1 px, then the full-quality one: both
paints are reported; a model that projects by search gets a coarse preview first).
Each time is taken at the end of the view widget's ``paintEvent`` for the new image (its
``painted`` signal, stamped as it is emitted): the event loop's polling of the wait does
not round it. Beside it the process CPU (every thread) of the move until that paint:
what the move costs the machine, which a shared machine's load does not inflate.
Then the CPU time of the generic central model's renders in this process (the
interactive view of a new yaw, then its full-quality view): the part of the latency the
load of a shared machine does not inflate. Runs offscreen unless a display is set.
Prints a markdown table.

Then, on the diagnostics step: choosing the model in use (fisheye ↔ generic central)
until every page has redrawn, and a click on a per-image error bar until Review shows
that image.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHILD = r"""
import sys, time
from PySide6.QtWidgets import QApplication
from PySide6.QtCore import QTimer
app = QApplication(sys.argv)
from app.main_window import MainWindow, load_style
load_style(app)
win = MainWindow(interactive=False)
win.open_demo()
win.show()
def check():
    if win.isVisible() and win.windowHandle() is not None and win.windowHandle().isExposed():
        app.processEvents()
        print("shown", flush=True)
        app.quit()
    else:
        QTimer.singleShot(5, check)
QTimer.singleShot(0, check)
app.exec()
"""


def launch_times(n: int) -> list[float]:
    out = []
    env = dict(os.environ)
    for _ in range(n):
        t0 = time.perf_counter()
        p = subprocess.Popen([sys.executable, "-c", CHILD], cwd=ROOT, env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        line = p.stdout.readline()
        t = time.perf_counter() - t0
        p.wait(60)
        if line.strip() == "shown":
            out.append(t)
    return out


def slider_times(moves: int) -> dict:
    from PySide6.QtCore import QEventLoop, QTimer
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication(sys.argv)
    from app.main_window import MainWindow

    win = MainWindow(interactive=False)
    win.resize(1500, 940)
    win.show()
    win.open_demo("ros_fisheye")

    def idle():
        loop = QEventLoop()
        while win.runner.busy():
            QTimer.singleShot(20, loop.quit)
            loop.exec()

    win.page["images"].detect()
    idle()
    cmp_page = win.page["comparison"]
    cmp_page.set_models(("fisheye",), cv=False)
    cmp_page.run()
    idle()
    win.page["chaining"].run()
    idle()
    persp = win.page["perspective"]
    pres = persp.presenter
    results = {}
    for name in ("fisheye", "generic-central"):
        win.state.choose(name)
        win.go_to("perspective")
        persp.sliders["yaw"].setValue(0)   # no move below goes back to it: none is cached
        wait_until(app, lambda: pres.up_to_date() and pres.shown_request[3] == 0.0, 120)
        first, full, cpu = [], [], []
        for k in range(moves):
            yaw = 5 * (k + 1) * (-1) ** k
            # (wall, process CPU, the full view of this move is the one painted) at the end
            # of each paint of a new image: the full view is done once it is painted, not
            # once its result has arrived (the quick view's paint may be the last one then)
            painted = []
            conn = persp.look.painted.connect(lambda: painted.append(
                (time.perf_counter(), time.process_time(),
                 pres.up_to_date() and pres.shown_request[3] == float(yaw))))
            t0, c0 = time.perf_counter(), time.process_time()
            persp.sliders["yaw"].setValue(yaw)
            wait_until(app, lambda: any(p[2] for p in painted), 120)
            persp.look.painted.disconnect(conn)
            done = next(p for p in painted if p[2])
            first.append(painted[0][0] - t0)
            full.append(done[0] - t0)
            cpu.append(done[1] - c0)
        results[name] = (first, full, cpu)
        if name == "generic-central":
            results["cpu"] = render_cpu(pres.last_request, moves)
    extra = diagnostics_times(app, win, moves)
    win.state._mark_clean()
    win.close()
    return results, extra


def render_cpu(request, moves: int) -> tuple[list, list]:
    """In-process CPU seconds (this thread) of the interactive render of new views like
    ``request`` and of the full-quality one after it (yaw off the slider's whole degrees:
    not cached)."""
    from app.steps.perspective.presenter import quick_request, render

    quick, full = [], []
    for k in range(moves):
        req = request._replace(yaw=5.5 * (k + 1) * (-1) ** k)
        t0 = time.thread_time()
        render(quick_request(req))
        t1 = time.thread_time()
        render(req)
        quick.append(t1 - t0)
        full.append(time.thread_time() - t1)
    return quick, full


def diagnostics_times(app, win, moves: int) -> dict:
    """On the diagnostics step: choosing the other model until every page has redrawn
    (the events drained), and a click on a per-image bar until Review shows that image."""
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    page, review = win.page["diagnostics"], win.page["review"]
    switch, click = [], []
    names = ("fisheye", "generic-central")
    for k in range(moves):
        win.go_to("diagnostics")
        page.tabs.setCurrentIndex(1)
        app.processEvents()
        t0 = time.perf_counter()
        win.state.choose(names[k % 2])
        app.processEvents()
        switch.append(time.perf_counter() - t0)
        iid = page.chart.ids[k % len(page.chart.ids)]
        review.show_image(page.chart.ids[(k + 1) % len(page.chart.ids)])
        win.go_to("diagnostics")
        app.processEvents()
        t0 = time.perf_counter()
        QTest.mouseClick(page.chart.viewport(), Qt.MouseButton.LeftButton,
                         pos=page.chart.bar_position(iid))
        wait_until(app, lambda: win.current_step() == "review" and review.presenter.current == iid,
                   30)
        app.processEvents()
        click.append(time.perf_counter() - t0)
    return {"switch": switch, "click": click}


def wait_until(app, cond, timeout_s):
    from PySide6.QtCore import QEventLoop, QTimer

    t0 = time.monotonic()
    loop = QEventLoop()
    while not cond():
        if time.monotonic() - t0 > timeout_s:
            raise TimeoutError("the GUI did not get there in time")
        QTimer.singleShot(5, loop.quit)
        loop.exec()


def row(what, model, values):
    ms = sorted(v * 1000 for v in values)
    p90 = ms[min(len(ms) - 1, int(round(0.9 * (len(ms) - 1))))]
    return f"| {what} | {model} | {statistics.median(ms):.0f} | {p90:.0f} | {len(ms)} |"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--launches", type=int, default=3)
    ap.add_argument("--moves", type=int, default=8)
    args = ap.parse_args(argv)
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    os.environ.setdefault("RAYCAL_HOME", str(Path(os.environ.get("TMPDIR", "/tmp")) / "raycal-bench-home"))
    launches = launch_times(args.launches)
    sliders, extra = slider_times(args.moves)
    print(f"platform: {os.environ.get('QT_QPA_PLATFORM') or 'display ' + os.environ.get('DISPLAY', '')}, "
          f"{os.cpu_count()} cores, perspective view 640×480\n")
    print("| measurement | model | median ms | p90 ms | n |")
    print("| --- | --- | ---: | ---: | ---: |")
    print(row("launch → window shown with the demo", "—", launches))
    print(row("choose the model in use → every page redrawn", "fisheye ↔ generic-central",
              extra["switch"]))
    print(row("per-image error bar click → its image in Review", "—", extra["click"]))
    cpu = sliders.pop("cpu")
    for name, (first, full, cpu_move) in sliders.items():
        if name == "fisheye":
            print(row("yaw slider → new view painted", name, full))
        else:
            print(row("yaw slider → first paint (the interactive view)", name, first))
            print(row("yaw slider → full view painted", name, full))
        print(row("process CPU, yaw slider → full view painted (all threads)", name, cpu_move))
    print(row("render CPU: interactive view (in-process)", "generic-central", cpu[0]))
    print(row("render CPU: full view after it (in-process)", "generic-central", cpu[1]))
    print(row("render CPU: both (in-process)", "generic-central", [a + b for a, b in zip(*cpu)]))
    ratio = statistics.median(sliders["generic-central"][1]) / statistics.median(sliders["fisheye"][1])
    print(f"\ngeneric-central / fisheye full view (median, same run): {ratio:.2f}×; "
          f"load average {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
