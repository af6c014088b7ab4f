"""The wheel carries every file of ``resources/`` (and the packages) as package data.

``make test`` builds the wheel first and passes it as ``$RAYCAL_WHEEL``; without it the
test builds one itself (slow).
"""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def source_files(folder: Path) -> set[str]:
    """Files under ``folder`` (relative to the repository root), byte-code left out."""
    return {p.relative_to(ROOT).as_posix() for p in folder.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"}


def missing_from(wheel: Path, folder: Path) -> list[str]:
    names = set(zipfile.ZipFile(wheel).namelist())
    return sorted(source_files(folder) - names)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    given = os.environ.get("RAYCAL_WHEEL")
    if given:
        return Path(given)
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--outdir", str(out), str(ROOT)],
                   check=True, capture_output=True)
    return next(out.glob("raycal-*.whl"))


@pytest.mark.slow
@pytest.mark.parametrize("folder", ["resources", "app", "core", "widgets"])
def test_the_wheel_carries_every_file(wheel, folder):
    if folder != "resources":
        # the packages' Python files only (a stray data file there is no package data)
        missing = [m for m in missing_from(wheel, ROOT / folder) if m.endswith(".py")]
    else:
        missing = missing_from(wheel, ROOT / folder)
    assert not missing, f"missing from {wheel.name}: {', '.join(missing)}"


def test_a_missing_resource_is_named(tmp_path):
    wheel = tmp_path / "raycal-0-py3-none-any.whl"
    files = sorted(source_files(ROOT / "resources"))
    with zipfile.ZipFile(wheel, "w") as z:
        for name in files[1:]:
            z.writestr(name, b"")
    assert missing_from(wheel, ROOT / "resources") == files[:1]
