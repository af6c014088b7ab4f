"""``raycal --self-test`` and ``--version``: every check passes on a sound install, a broken
one fails naming its check, and the perspective check tells a wrong model."""
from __future__ import annotations

import pytest

pytest.importorskip("pytestqt")

import resources  # noqa: E402
from app import __version__, selftest  # noqa: E402
from app.cli import main  # noqa: E402


def test_version_comes_from_the_package(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"raycal {__version__}"


def test_every_check_passes_and_prints_a_line(qapp, monkeypatch, tmp_path):
    monkeypatch.setenv("RAYCAL_HOME", str(tmp_path / "mine"))
    lines: list[str] = []
    assert selftest.run(lines.append) == 0
    names = [name for name, _check in selftest.CHECKS]
    assert [ln.split(":")[0] for ln in lines[:-1]] == [f"ok   {n}" for n in names]
    assert lines[-1].startswith(f"self-test passed: {len(names)} checks")
    assert "imported from" in lines[0] and __version__ in lines[0]
    # the user's settings folder is left alone and restored
    assert not (tmp_path / "mine").exists()
    import os
    assert os.environ["RAYCAL_HOME"] == str(tmp_path / "mine")


def test_a_missing_resource_fails_its_check_by_name(qapp, monkeypatch, tmp_path):
    real = resources.path
    (tmp_path / "icons").mkdir()
    monkeypatch.setattr(resources, "path", lambda *p: real(*p) if p and p[0] == "demo" else
                        tmp_path.joinpath(*p))
    lines: list[str] = []
    assert selftest.run(lines.append) == 1
    assert lines[-2].startswith("FAIL resources:") and "style.qss" in lines[-2]
    assert lines[-1] == "self-test failed: resources"


def test_the_perspective_check_fails_on_a_wrong_model():
    from core.sim import make_camera

    ctx: dict = {}
    selftest.check_calibration(ctx)
    assert "where a pinhole sees them" in selftest.check_perspective(ctx)
    # the simulator's nominal fisheye: the true one's parameters differ by a few per cent
    ctx["model"] = make_camera("fisheye", image_size=(640, 480), seed=None)
    with pytest.raises(ArithmeticError, match="corners off by"):
        selftest.check_perspective(ctx)
