"""The thesis-experiment benchmark (benchmarks/thesis/) runs and gives sane numbers: E2
(central calibration with 3 grids of different sizes) in its quick mode, and E11's
minimum pixel counts of the planar non-central system."""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import pytest

_PACKAGE = Path(__file__).parents[2] / "benchmarks" / "thesis"


@pytest.fixture(scope="module")
def thesis():
    """The benchmarks/thesis package, imported from its folder (benchmarks/ is not a package:
    its scripts run as ``python benchmarks/X.py``)."""
    spec = importlib.util.spec_from_file_location("thesis", _PACKAGE / "__init__.py",
                                                  submodule_search_locations=[str(_PACKAGE)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["thesis"] = mod                      # submodules and dataclasses resolve it
    spec.loader.exec_module(mod)
    for name in ("common", "e02_central", "e11_rank"):
        importlib.import_module(f"thesis.{name}")
    return mod


@pytest.mark.parametrize("typ", ["pinhole", "fisheye"])
def test_e2_quick_is_exact_without_noise_and_accurate_with_it(thesis, typ):
    e2, common = thesis.e02_central, thesis.common
    exact = e2.e2_run(typ, quick=True, sigma=0.0)
    for key in ("ang", "rot"):
        assert exact[key] < 1e-7, (key, exact[key])
    for key in ("cen", "tr"):                    # % scene
        assert exact[key] < 1e-7, (key, exact[key])
    assert exact["nullity"] == 1
    noisy = e2.e2_run(typ, quick=True, sigma=common.SIGMA)
    assert noisy["rays"] >= 50
    assert 1e-5 < noisy["ang"] < 0.01            # rad: noise shows, but the rays are good
    assert noisy["cen"] < 0.5                    # % scene
    # synthesised straight lines stay straight to well under 1 % of their length
    assert noisy["straight"] < 0.5
    assert noisy["straight0"] <= noisy["straight"] + 1e-9


def test_e11_minimum_pixels_of_the_planar_noncentral_system(thesis):
    e11, common = thesis.e11_rank, thesis.common
    assert e11.min_pixels("noncentral_planar", "noncentral", True, 3, 1) == 11
    sec = common.Section("X", "t", "s", tables=[("", ["a", "b"], [[1, 0.0117]])])
    text = common.render(sec)
    assert "| 1 | 0.0117 |" in text
