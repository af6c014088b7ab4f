"""Fuzzing the file loaders (strategies in benchmarks/fuzz_strategies.py, shared with
benchmarks/fuzz.py): whatever bytes or well-typed-but-wrong documents a file holds, each
loader returns its result or raises its one error type with a one-line reason — never
another exception."""
from __future__ import annotations

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402

from fuzzing import strategies as loader_fuzz  # noqa: E402

FUZZ = settings(max_examples=150, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.filter_too_much])

CASES = [(loader, label, strategy) for loader in loader_fuzz.LOADERS
         for label, strategy in loader.strategies]


@pytest.mark.parametrize("loader,label,strategy", CASES,
                         ids=[f"{c[0].name}-{c[1]}".replace(" ", "_") for c in CASES])
def test_loader_accepts_or_refuses_with_its_own_error(loader, label, strategy):
    @FUZZ
    @given(strategy)
    def one(data):
        assert loader.check(data) in ("accepted", "refused")

    one()


def test_the_base_documents_load():
    """The mutations start from valid files (else the fuzzers test nothing)."""
    assert set(loader_fuzz.base_outcomes().values()) == {"accepted"}
