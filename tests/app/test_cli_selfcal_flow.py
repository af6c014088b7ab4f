"""``raycal selfcal --sequence KIND:DIR_OR_GLOB … -o model.json`` (and ``IMAGES… --motion
rotation|translation``): the sequences and their motion types reach the matching and the
solver in order; the model and the report are written; bad or degenerate input exits 2
with a one-line reason. The matching and the solver are stubbed here (their own tests
cover them): what is checked is the command."""
from __future__ import annotations

import json
import sys
import types

import cv2
import numpy as np
import pytest

from app.cli import main
from core.selfcal.errors import SelfCalibrationError
from core.selfcal.flow_curves import FlowCurve, MotionFlow
from core.sim import make_camera


def write_images(folder, n, size=(160, 120)):
    folder.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        cv2.imwrite(str(folder / f"f{k:02d}.png"), np.full(size[::-1], 20 * k, np.uint8))
    return folder


class Result:
    def __init__(self, model):
        self.model, self.ambiguity = model, "rotation" if model is not None else "affine"
        self.pixels, self.directions = np.zeros((3, 2)), np.eye(3)
        self.warnings = ("rot2: only 4 closed flow curves",)

    def report(self):
        return {"alpha_deg": 12.5, "rays": np.arange(3)}


@pytest.fixture
def stubs(monkeypatch):
    """motion_flow(s) and self_calibrate_flow replaced by recorders; returns the calls."""
    import core.selfcal
    calls = {"flow": [], "solve": []}
    cam = make_camera("pinhole", image_size=(160, 120))

    def motion_flow(images, kind, name, *, progress=None, cancel=None):
        calls["flow"].append((name, kind, len(images), images[0].shape))
        curve = FlowCurve(np.array([[10.0, 10], [20, 12], [30, 15]]), name)
        return MotionFlow(name, kind, (curve,), theta=0.1 if kind == "rotation" else None)

    def motion_flows(sequences, *, progress=None, cancel=None):
        return [motion_flow(images, kind, name) for images, kind, name in sequences]

    def solve(motions, size, *, progress=None, cancel=None):
        calls["solve"].append(([m.name for m in motions], size))
        if calls.get("refuse"):
            raise SelfCalibrationError(calls["refuse"])
        if calls.get("singular"):
            raise np.linalg.LinAlgError("SVD did not converge")
        return Result(None if calls.get("affine") else cam)
    monkeypatch.setitem(sys.modules, "core.selfcal.flow", types.SimpleNamespace(motion_flow=motion_flow,
                                                                                motion_flows=motion_flows))
    monkeypatch.setattr(core.selfcal, "self_calibrate_flow", solve, raising=False)
    return calls


def test_sequences_are_matched_and_solved_in_order(stubs, tmp_path, capsys):
    r1 = write_images(tmp_path / "r1", 3)
    r2 = write_images(tmp_path / "r2", 4)
    t1 = write_images(tmp_path / "t1", 2)
    out, rep = tmp_path / "model.json", tmp_path / "r.json"
    code = main(["selfcal", "--sequence", f"rotation:{r1}", "--sequence", f"rotation:{r2}/*.png",
                 "--sequence", f"translation:{t1}", "--report", str(rep), "-o", str(out)])
    assert code == 0
    assert stubs["flow"] == [("rot1", "rotation", 3, (120, 160)), ("rot2", "rotation", 4, (120, 160)),
                             ("tr1", "translation", 2, (120, 160))]
    assert stubs["solve"] == [(["rot1", "rot2", "tr1"], (160, 120))]
    assert json.loads(out.read_text())["model"] == "pinhole"
    r = json.loads(rep.read_text())
    assert [s["name"] for s in r["sequences"]] == ["rot1", "rot2", "tr1"]
    assert r["sequences"][0]["theta_deg"] == pytest.approx(np.degrees(0.1))
    assert r["solver"]["rays"] == [0, 1, 2] and r["warnings"] == ["rot2: only 4 closed flow curves"]
    text = capsys.readouterr().out
    assert "rot1 (rotation, 3 images): 1 flow curves" in text and "warning: rot2" in text


def test_images_with_a_motion_are_one_sequence(stubs, tmp_path):
    r1 = write_images(tmp_path / "r1", 3)
    t1 = write_images(tmp_path / "t1", 2)
    code = main(["selfcal", *sorted(str(p) for p in r1.iterdir()), "--motion", "rotation",
                 "--sequence", f"translation:{t1}", "-o", str(tmp_path / "m.json")])
    assert code == 0 and [c[:2] for c in stubs["flow"]] == [("rot1", "rotation"), ("tr1", "translation")]


def run_bad(capsys, argv):
    code = main(["selfcal", *argv])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "Traceback" not in err and len(err.splitlines()) == 1
    return err


def test_a_refusal_exits_2_with_the_reason(stubs, tmp_path, capsys):
    stubs["refuse"] = "both rotations share one axis: the cone offsets are undetermined"
    r1 = write_images(tmp_path / "r1", 3)
    err = run_bad(capsys, ["--sequence", f"rotation:{r1}", "-o", str(tmp_path / "m.json")])
    assert "share one axis" in err and not (tmp_path / "m.json").exists()


def test_a_numerical_failure_of_the_solver_exits_2(stubs, tmp_path, capsys):
    stubs["singular"] = True
    r1 = write_images(tmp_path / "r1", 3)
    err = run_bad(capsys, ["--sequence", f"rotation:{r1}", "-o", str(tmp_path / "m.json")])
    assert "solver failed" in err and "SVD" in err


def test_translations_only_write_no_model_but_the_affine_rays(stubs, tmp_path, capsys):
    stubs["affine"] = True
    t1 = write_images(tmp_path / "t1", 2)
    rep, out = tmp_path / "r.json", tmp_path / "m.json"
    err = run_bad(capsys, ["--sequence", f"translation:{t1}", "--report", str(rep), "-o", str(out)])
    assert "affine transform" in err and not out.exists()
    r = json.loads(rep.read_text())
    assert r["ambiguity"] == "affine" and np.asarray(r["directions"]).shape == (3, 3)


def test_bad_input_exits_2_with_one_line(stubs, tmp_path, capsys):
    r1 = write_images(tmp_path / "r1", 3)
    big = write_images(tmp_path / "big", 2, size=(200, 100))
    one = write_images(tmp_path / "one", 1)
    o = ["-o", str(tmp_path / "m.json")]
    assert "KIND:DIR_OR_GLOB" in run_bad(capsys, ["--sequence", f"spin:{r1}", *o])
    assert "KIND:DIR_OR_GLOB" in run_bad(capsys, ["--sequence", str(r1), *o])
    assert "found 1" in run_bad(capsys, ["--sequence", f"rotation:{one}", *o])
    assert "found 0" in run_bad(capsys, ["--sequence", f"rotation:{tmp_path / 'nowhere'}", *o])
    assert "one camera" in run_bad(capsys, ["--sequence", f"rotation:{r1}",
                                            "--sequence", f"translation:{big}", *o])
    assert "--sequence KIND" in run_bad(capsys, [str(r1 / "f00.png"), str(r1 / "f01.png"),
                                                 "--motion", "mixed", *o])
    assert "no image sequence" in run_bad(capsys, ["--motion", "mixed", *o])
    assert "at least 2" in run_bad(capsys, [str(r1 / "f00.png"), "--motion", "rotation", *o])
    assert "cannot read" in run_bad(capsys, [str(r1 / "f00.png"), str(tmp_path / "x.png"),
                                             "--motion", "translation", *o])
    assert "planar-radial" in run_bad(capsys, ["--sequence", f"rotation:{r1}", "--motion",
                                               "planar-radial", *o])
    assert "folder" in run_bad(capsys, ["--sequence", f"rotation:{r1}", "--report", str(tmp_path / "no" / "r.json"), *o])
    assert not stubs["solve"]


@pytest.mark.slow
@pytest.mark.parametrize("scene_seed, translation_frames", [(1, 3), (2, 3), (1, 4)])
def test_rendered_sequences_are_self_calibrated(tmp_path, capsys, scene_seed, translation_frames):
    """No stub: the textured room rendered through a simulated pinhole under two rotations
    (4° and 5° per frame, axes 20° apart, 4 frames) and a translation (3 or 4 frames); dense
    matching, flow curves (each rotation seeded at the other's centre pixel) and the metric
    solver recover the rays up to a rotation (measured: median 0.10° / 0.08° / 0.08°, 95 %
    0.23° / 0.54° / 0.25° for the three cases)."""
    from app.steps.flowcal.demo import demo_flows, render_sequences
    from core.models import model_from_dict
    from core.sim.flow_truth import ray_errors

    seqs = render_sequences(tmp_path / "seq", size=(320, 240), scene_seed=scene_seed,
                            translation_frames=translation_frames)
    cam, _ = demo_flows((320, 240))
    out, rep = tmp_path / "model.json", tmp_path / "r.json"
    argv = ["selfcal", "--report", str(rep), "-o", str(out)]
    for name, kind, paths in seqs:
        argv += ["--sequence", f"{kind}:{tmp_path / 'seq' / name}"]
    assert main(argv) == 0
    r = json.loads(rep.read_text())
    thetas = [s["theta_deg"] for s in r["sequences"]]
    assert thetas[0] == pytest.approx(4.0, abs=0.02) and thetas[1] == pytest.approx(5.0, abs=0.02)
    assert all(s["n_closed"] >= 5 for s in r["sequences"][:2]) and r["ambiguity"] == "rotation"
    model = model_from_dict(json.loads(out.read_text()))
    err = np.degrees(ray_errors(cam, model.pixels, model.directions))
    assert len(err) > 500 and np.median(err) < 0.4 and np.percentile(err, 95) < 1.0   # degrees


def test_four_rendered_translations_take_the_traced_path(tmp_path, capsys):
    """No stub: 4 translations of a rendered 320×240 fisheye (5 frames each); the advice,
    predicted from the FOEs before the solve, says the directions suit the construction;
    the solve takes the traced path to affine rays (exit 2: no metric model), reported
    with the rays (measured: 109 rays, median 2.0°, after the best 3×3 transform)."""
    from app.steps.flowcal.demo import render_translations
    from core.sim.flow_truth import ray_errors

    cam, seqs = render_translations(tmp_path / "seq")
    rep, out = tmp_path / "r.json", tmp_path / "m.json"
    argv = ["selfcal", "--report", str(rep), "-o", str(out)]
    for name, kind, _paths in seqs:
        argv += ["--sequence", f"{kind}:{tmp_path / 'seq' / name}"]
    assert main(argv) == 2 and not out.exists()
    cap = capsys.readouterr()
    assert "note: the FOEs suit the 4-translation construction" in cap.out
    assert "traced path" in cap.err and "affine" in cap.err
    r = json.loads(rep.read_text())
    assert r["solver"]["path"] == "traced" and r["advice"]["suits"] and r["ambiguity"] == "affine"
    err = np.degrees(ray_errors(cam, np.asarray(r["pixels"]), np.asarray(r["directions"]), "affine"))
    err = err[np.isfinite(err)]
    assert len(err) > 60 and np.median(err) < 4.0
