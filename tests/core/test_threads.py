"""Raycal sets its BLAS threads itself (core.threads)."""
import numpy as np
from threadpoolctl import threadpool_info

from core.threads import LARGE_PROBLEM, blas_threads


def _blas_threads():
    return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


def test_a_small_problem_runs_on_one_blas_thread_and_the_setting_is_restored():
    np.ones((2, 2)) @ np.ones((2, 2))          # numpy's BLAS is loaded
    before = _blas_threads()
    with blas_threads(100):
        assert _blas_threads() == {1}
    assert _blas_threads() == before


def test_a_large_problem_gets_every_core():
    import os

    with blas_threads(LARGE_PROBLEM):
        assert _blas_threads() == {os.cpu_count()}
