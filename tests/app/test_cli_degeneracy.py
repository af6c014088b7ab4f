"""``raycal calibrate`` on a degenerate scene (issue #19): the warnings naming the
configuration and the undetermined parameters reach stderr and the ``--report`` JSON
(docs/algorithms.md §10.4)."""
from __future__ import annotations

import json

import pytest

from app.cli import main


@pytest.mark.parametrize("mode,name", [("parallel", "parallel"),
                                       ("translation", "pure translation")])
def test_calibrate_reports_degenerate_configuration(tmp_path, capsys, mode, name):
    sim, session, report = tmp_path / "sim", tmp_path / "S.raycal", tmp_path / "r.json"
    assert main(["simulate", "--camera", "pinhole", "--grids", "6", "--noise", "0.3",
                 "--seed", "1", "--mode", mode, "--no-images", "-o", str(sim)]) == 0
    assert main(["import-matches", str(sim / "correspondences.csv"), "-o", str(session)]) == 0
    capsys.readouterr()
    assert main(["calibrate", str(session), "--model", "pinhole", "--no-cv",
                 "--report", str(report)]) == 0
    err = capsys.readouterr().err
    lines = [w for w in err.splitlines() if w.startswith("warning: degenerate configuration")]
    assert len(lines) == 1 and name in lines[0] and "fx ±" in lines[0], err
    warns = json.loads(report.read_text())["models"][0]["warnings"]
    assert any(w.startswith("degenerate configuration") and name in w and "fx ±" in w
               for w in warns), warns
