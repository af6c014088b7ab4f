"""Start time of the desktop bundle against the source tree, measured in the same run.

    .venv/bin/python installer/start_time.py [--bundle dist/raycal/raycal] [--runs 3]

Each run starts ``raycal --self-test`` (offscreen) and times, from the process start,
the line of its "main window" check: the imports, the window shown and the demo
opened. Runs alternate between the two, so a loaded machine slows both alike; the
medians and their ratio are printed as a markdown table.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def time_to_window(cmd: list[str], env: dict) -> float:
    """Seconds from starting ``cmd`` to its self-test's "ok   main window" line."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                         env=env, cwd=os.environ.get("TMPDIR", "/tmp"))
    shown = float("nan")
    for line in p.stdout:
        if line.startswith("ok   main window"):
            shown = time.perf_counter() - t0
    if p.wait() != 0:
        raise SystemExit(f"{cmd[0]} --self-test failed")
    return shown


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bundle", default=str(ROOT / "dist" / "raycal" / "raycal"))
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args(argv)
    env = dict(os.environ, PYTHONUNBUFFERED="1", QT_QPA_PLATFORM="offscreen",
               OPENBLAS_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    cmds = {"source tree (python -m app)": ([sys.executable, "-m", "app", "--self-test"],
                                            dict(env, PYTHONPATH=str(ROOT))),
            f"bundle ({args.bundle})": ([args.bundle, "--self-test"], env)}
    times: dict[str, list[float]] = {k: [] for k in cmds}
    for _ in range(args.runs):
        for k, (cmd, e) in cmds.items():
            times[k].append(time_to_window(cmd, e))
    med = {k: statistics.median(v) for k, v in times.items()}
    print("| start → window shown with the demo | median s | runs s |\n| --- | --- | --- |")
    for k, v in times.items():
        print(f"| {k} | {med[k]:.1f} | {', '.join(f'{x:.1f}' for x in v)} |")
    src, bun = med.values()
    print(f"| bundle / source | {bun / src:.2f} | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
