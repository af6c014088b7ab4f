"""Independent work items run in worker processes, with progress and a prompt cancel.

Every worker is a "spawn" process (safe from a GUI thread or any threaded process)
whose BLAS and OpenCV use one thread each: small problems solved side by side on all
cores instead of one problem's threads oversubscribing them. The pool is kept between
runs (starting a worker costs about a second of imports) and dropped on cancel, on a
crashed worker and at exit; a worker whose parent is killed exits. With one worker the items run in this process, under the
same one-thread limits, so results do not depend on the number of workers.

    from core.pool import run_jobs
    results = run_jobs(fit, items, workers=2, progress=progress, cancel=cancel,
                       describe=lambda item, result: f"{item} done")

``fit(item, cancel)`` must be a module-level function (it is pickled by reference);
in a worker ``cancel`` is None: a cancel terminates the workers instead, so it takes
effect at once and leaves no process behind.
"""
from __future__ import annotations

import concurrent.futures as cf
import importlib
import multiprocessing as mp
import os
import threading
import time

import cv2
from threadpoolctl import threadpool_limits

from core.jobs import Cancelled, Reporter, is_cancelled

POLL_S = 0.1        # how often the parent checks the cancel flag while items run
PARENT_POLL_S = 0.5  # how often a worker checks that its parent is alive
_POOL: dict = {}


def default_workers() -> int:
    """All cores of this machine (those this process may run on)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:             # not Linux
        return max(1, os.cpu_count() or 1)


def one_thread():
    """Limit every loaded BLAS to one thread (numpy, scipy and OpenCV each bring an
    OpenBLAS; scipy's is loaded here first so that it is limited too): a context manager,
    or in effect for good when not used as one."""
    importlib.import_module("scipy.linalg")
    return threadpool_limits(1)


def _exit_with_parent(parent: int) -> None:
    """A worker whose parent (pid ``parent``) died — killed, not shut down, maybe while
    this worker was still starting — exits instead of finishing its item as an orphan."""
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def init_worker(parent: int) -> None:
    """A spawn worker's set-up: one BLAS and one OpenCV thread (the workers are the
    parallelism), and exit when the parent ``parent`` (pid) dies."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"          # a BLAS loaded later in this worker
    one_thread()
    cv2.setNumThreads(1)
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()


def _pool(n_workers: int) -> cf.ProcessPoolExecutor:
    ex = _POOL.get("ex")
    if ex is None or _POOL.get("n") != n_workers:
        drop_pool()
        ex = cf.ProcessPoolExecutor(n_workers, mp_context=mp.get_context("spawn"),
                                    initializer=init_worker, initargs=(os.getpid(),))
        _POOL.update(ex=ex, n=n_workers)
    return ex


def drop_pool(terminate: bool = False) -> None:
    """Shut the kept pool down; terminate: kill its workers first (a cancel)."""
    ex = _POOL.pop("ex", None)
    _POOL.pop("n", None)
    if ex is None:
        return
    procs = list((getattr(ex, "_processes", None) or {}).values())
    if terminate:
        for p in procs:
            p.terminate()
    ex.shutdown(wait=True, cancel_futures=True)
    for p in procs:
        p.join(timeout=5)


def run_jobs(fn, items, *, workers: int | None = None, progress=None, cancel=None,
             describe=None) -> list:
    """[fn(item, cancel) for item in items], the items run in ``workers`` processes
    (default :func:`default_workers`; 1: in this process). Results are in item order.

    progress(done, total, message) after each finished item, message
    ``describe(item, result)`` (default ""); cancel: see core.jobs — raises
    :class:`core.jobs.Cancelled` once set, the running items' workers killed. An
    exception raised by an item is raised here, the other items abandoned.
    """
    items = list(items)
    rep = Reporter(progress, cancel, total=len(items))
    rep.check()
    n = max(1, min(int(workers or default_workers()), len(items) or 1))
    say = describe or (lambda item, result: "")
    if n == 1:
        out, cv_threads = [], cv2.getNumThreads()
        cv2.setNumThreads(1)
        try:
            with one_thread():
                for it in items:
                    out.append(fn(it, cancel))
                    rep.step(say(it, out[-1]))
        finally:
            cv2.setNumThreads(cv_threads)
        return out
    ex = _pool(n)
    futs = {ex.submit(fn, it, None): k for k, it in enumerate(items)}
    out: dict[int, object] = {}
    try:
        pending = set(futs)
        while pending:
            done, pending = cf.wait(pending, timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
            for f in sorted(done, key=futs.get):
                k = futs[f]
                out[k] = f.result()
                rep.step(say(items[k], out[k]))
            if is_cancelled(cancel):
                raise Cancelled("cancelled")
    except BaseException:
        drop_pool(terminate=True)
        raise
    return [out[k] for k in range(len(items))]
