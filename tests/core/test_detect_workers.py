"""Detection's worker processes (``core.targets.detect``'s kept pool) exit when the
process that started them is killed: no orphan keeps a core busy."""
from __future__ import annotations

import os
import subprocess
import sys
import time

from test_compare_parallel import alive

KILLED_PARENT = """
import multiprocessing as mp, os, signal, time
from core.targets.detect import start_workers
start_workers(2)
deadline = time.monotonic() + 120
while len(mp.active_children()) < 2 and time.monotonic() < deadline:
    time.sleep(0.05)
print(" ".join(str(p.pid) for p in mp.active_children()), flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_detection_workers_exit_when_their_parent_is_killed(tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", KILLED_PARENT], capture_output=True,
                         text=True, env=env, cwd=tmp_path, timeout=300).stdout
    pids = [int(p) for p in out.split()]
    assert len(pids) == 2
    deadline = time.monotonic() + 60           # generous: a loaded machine
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(alive(p) for p in pids)
