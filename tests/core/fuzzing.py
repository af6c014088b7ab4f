"""The loaders' fuzz strategies, ``benchmarks/fuzz_strategies.py``, for the suite's bounded
runs: benchmarks/ is not a package (its scripts run as ``python benchmarks/X.py``), so the
module is loaded from its file, once."""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

_NAME = "fuzz_strategies"


def _load():
    if _NAME not in sys.modules:
        path = Path(__file__).resolve().parents[2] / "benchmarks" / f"{_NAME}.py"
        spec = importlib.util.spec_from_file_location(_NAME, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[_NAME] = mod                         # its dataclasses resolve it
        spec.loader.exec_module(mod)
    return sys.modules[_NAME]


strategies = _load()
