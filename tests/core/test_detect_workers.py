"""Detection's worker processes (``core.targets.detect``'s kept pool) exit when the
process that started them is killed: no orphan keeps a core busy."""
from __future__ import annotations

from test_compare_parallel import assert_orphans_exit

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
    assert_orphans_exit(KILLED_PARENT, tmp_path)
