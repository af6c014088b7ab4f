"""The comparison's work items — each model's fit and each of its folds — run in worker
processes (core.pool): the same figures with one worker or two, progress per item, and a
cancel that stops at once and leaves no worker process behind."""
import os
import threading

import numpy as np
import pytest

from core.calib.compare import FOLDS, compare_models, cross_validate
from core.jobs import Cancelled
from core.pool import drop_pool
from core.sim.scenes import sparse_scene

MODELS = ("pinhole", "generic-central")


@pytest.fixture(scope="module")
def ms():
    return sparse_scene("fisheye", K=6, seed=1, noise_px=0.3, cols=8, rows=6)[0]


def figures(cmp):
    keys = ("rms_px", "cv_rms_px", "cv_coverage", "cv_penalty_px", "ray_point_rms")
    return {r["model"]: [r.get(k, np.nan) for k in keys] for r in cmp.rows}


def test_one_worker_or_two_give_the_same_figures(ms):
    seen = []
    one = compare_models(ms, MODELS, workers=1)
    two = compare_models(ms, MODELS, workers=2, progress=lambda d, t, m: seen.append((d, t, m)))
    assert not one.failed and not two.failed
    assert one.recommended == two.recommended and one.reason == two.reason
    a, b = figures(one), figures(two)
    assert a.keys() == b.keys() == set(MODELS)
    for name in MODELS:
        np.testing.assert_allclose(b[name], a[name], rtol=1e-9, atol=1e-12, err_msg=name)
        for iid, r in one.calibrations[name].residuals_px.items():
            np.testing.assert_allclose(two.calibrations[name].residuals_px[iid], r,
                                       rtol=1e-8, atol=1e-10)
    total = len(MODELS) * (1 + FOLDS)
    assert [d for d, _, _ in seen] == list(range(1, total + 1))
    assert all(t == total for _, t, _ in seen)
    assert any("fold" in m for _, _, m in seen) and any("calibrated" in m for _, _, m in seen)
    for name in MODELS:
        assert len(two.timings[name]["folds_s"]) == FOLDS
        assert all(c > 0 and t > 0 for c, t in two.timings[name]["folds_s"])


def test_cross_validate_alone_matches_the_comparison(ms):
    cmp = compare_models(ms, ("pinhole",), workers=1)
    cv = cross_validate(ms, "pinhole", workers=2)
    assert cv["cv_rms_px"] == pytest.approx(cmp.rows[0]["cv_rms_px"], rel=1e-9)
    assert not cv["failed_folds"] and len(cv["fold_times_s"]) == FOLDS


def alive(pid):
    """The process exists and is not a zombie (an orphan's end, not yet reaped by init)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return True


def test_cancel_stops_the_workers_at_once(ms):
    """Cancelled while the workers run generic fits (which check no cancel flag in a
    worker): they are killed, no item is reported after the cancel, no worker is left."""
    import multiprocessing as mp

    drop_pool()                       # the workers counted below are this run's
    before = set(mp.active_children())  # another pool's (detection) stay
    cancel, seen, pids = threading.Event(), [], []

    def watch():
        while not cancel.is_set():
            kids = set(mp.active_children()) - before
            if len(kids) == 2:
                pids.extend(p.pid for p in kids)
                cancel.set()
            cancel.wait(0.05)

    threading.Thread(target=watch, daemon=True).start()
    with pytest.raises(Cancelled):
        compare_models(ms, ("generic-noncentral", "generic-axial", "pinhole"), workers=2,
                       progress=lambda d, t, m: seen.append(d), cancel=cancel)
    assert len(seen) < 3 * (1 + FOLDS)
    assert len(set(pids)) == 2 and not any(alive(p) for p in pids)
    assert not set(mp.active_children()) - before


def test_a_cancel_before_the_start_runs_nothing(ms):
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(Cancelled):
        compare_models(ms, MODELS, workers=2, cancel=cancel)


KILLED_PARENT = """
import multiprocessing as mp, os, signal, sys, threading, time
from core.calib.compare import compare_models
from core.sim.scenes import sparse_scene
ms = sparse_scene("fisheye", K=6, seed=1, noise_px=0.3, cols=8, rows=6)[0]
def kill_when_running():
    while len(mp.active_children()) < 2:
        time.sleep(0.05)
    print(" ".join(str(p.pid) for p in mp.active_children()), flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
threading.Thread(target=kill_when_running, daemon=True).start()
compare_models(ms, ("generic-noncentral", "generic-axial"), workers=2)
"""


def assert_orphans_exit(script: str, cwd, n_workers: int = 2) -> None:
    """Run ``script`` in a new Python process; it prints its worker pids and kills itself
    (no shutdown, no cancel): every one of those workers must exit soon after."""
    import subprocess
    import sys
    import time

    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True,
                         text=True, env=env, cwd=cwd, timeout=300).stdout
    pids = [int(p) for p in out.split()]
    assert len(pids) == n_workers
    deadline = time.monotonic() + 60           # generous: a loaded machine
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(p) for p in pids)


def test_workers_exit_when_their_parent_is_killed(tmp_path):
    """A killed comparison (no shutdown, no cancel) leaves no orphan worker behind."""
    assert_orphans_exit(KILLED_PARENT, tmp_path)
