"""The thesis-experiment benchmark (benchmarks/thesis_experiments.py) runs and gives sane
numbers: E2 (central calibration with 3 grids of different sizes) in its quick mode,
and E11's minimum pixel counts of the planar non-central system."""
from __future__ import annotations

import importlib.util
import os
import sys

import pytest

_PATH = os.path.join(os.path.dirname(__file__), "..", "..", "benchmarks", "thesis_experiments.py")


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("thesis_experiments", _PATH)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["thesis_experiments"] = mod          # dataclasses resolve their module
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("typ", ["pinhole", "fisheye"])
def test_e2_quick_is_exact_without_noise_and_accurate_with_it(bench, typ):
    exact = bench.e2_run(typ, quick=True, sigma=0.0)
    for key in ("ang", "rot"):
        assert exact[key] < 1e-7, (key, exact[key])
    for key in ("cen", "tr"):                    # % scene
        assert exact[key] < 1e-7, (key, exact[key])
    assert exact["nullity"] == 1
    noisy = bench.e2_run(typ, quick=True, sigma=bench.SIGMA)
    assert noisy["rays"] >= 50
    assert 1e-5 < noisy["ang"] < 0.01            # rad: noise shows, but the rays are good
    assert noisy["cen"] < 0.5                    # % scene
    # synthesised straight lines stay straight to well under 1 % of their length
    assert noisy["straight"] < 0.5
    assert noisy["straight0"] <= noisy["straight"] + 1e-9


def test_e11_minimum_pixels_of_the_planar_noncentral_system(bench):
    assert bench.min_pixels("noncentral_planar", "noncentral", True, 3, 1) == 11
    sec = bench.Section("X", "t", "s", tables=[("", ["a", "b"], [[1, 0.0117]])])
    text = bench.render(sec)
    assert "| 1 | 0.0117 |" in text
