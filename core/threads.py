"""BLAS threads, chosen by Raycal rather than left to OpenBLAS's default (threadpoolctl).

A small problem (a parametric calibration: tens to hundreds of unknowns) runs fastest
on one BLAS thread — with the default of one thread per core its tiny matrix products
spend their time waking and synchronising threads, and beside another busy process
they oversubscribe the cores. One large solve uses every core; a worker process of a
pool takes one thread (:func:`core.pool.init_worker`), the pool supplying the parallelism.

Synopsis::

    with blas_threads(n_unknowns):      # 1 thread below LARGE_PROBLEM unknowns, else all
        ...
"""
from __future__ import annotations

import functools
import os

#: unknowns from which a solve gets every core's BLAS thread
LARGE_PROBLEM = 2000


@functools.lru_cache(maxsize=1)
def _controller():
    """The libraries loaded when first asked (numpy's and scipy's OpenBLAS, …)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def blas_threads(n_unknowns: int):
    """Context manager limiting the BLAS threads for a solve with ``n_unknowns``
    unknowns: 1 below :data:`LARGE_PROBLEM`, else the machine's cores."""
    n = 1 if n_unknowns < LARGE_PROBLEM else (os.cpu_count() or 1)
    return _controller().limit(limits=n, user_api="blas")
