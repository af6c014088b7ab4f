"""``raycal selfcal --sequence rotation:DIR_OR_GLOB --sequence translation:… -o model.json``
(or ``IMAGES... --motion rotation|translation``): generic self-calibration of a central
camera from image sequences of pure rotations and pure translations (docs/algorithms.md
§8). Each sequence is one motion, its type given explicitly; its images, in order, are
matched densely into flow curves, then the curves of all motions are solved together.
The model is written up to the ambiguity the solver states (a global rotation).
"""
from __future__ import annotations

import glob
import json
import math
from pathlib import Path

from app.cli import UserError
from app.commands.common import ProgressBar, check_report_path, write_report

KINDS = ("rotation", "translation")


def sequence_files(spec: str) -> list[str]:
    """The images of a sequence spec: a folder (its image files), or a glob, sorted by name."""
    from app.images import image_files

    p = Path(spec)
    files = image_files(p) if p.is_dir() else sorted(f for f in glob.glob(spec) if Path(f).is_file())
    if len(files) < 2:
        raise UserError(f"sequence {spec}: at least 2 images needed, found {len(files)}")
    return files


def parse_sequence(text: str) -> tuple[str, str]:
    """``KIND:DIR_OR_GLOB`` → (kind, spec)."""
    kind, sep, spec = text.partition(":")
    if not sep or kind not in KINDS or not spec:
        raise UserError(f"--sequence must be KIND:DIR_OR_GLOB with KIND one of {', '.join(KINDS)}, "
                        f"got {text!r}")
    return kind, spec


def sequences(args) -> list[tuple[str, str, list[str]]]:
    """(name, kind, image files) of every sequence the arguments give."""
    given = [parse_sequence(s) for s in args.sequence or ()]
    out = []
    if args.images:
        if args.motion not in KINDS:
            raise UserError("images given with --motion mixed: give each motion's sequence as "
                            "--sequence KIND:DIR_OR_GLOB instead")
        out.append((args.motion, list(args.images)))
    out += [(kind, sequence_files(spec)) for kind, spec in given]
    if not out:
        raise UserError("no image sequence: give IMAGES... --motion rotation|translation or "
                        "--sequence KIND:DIR_OR_GLOB (repeatable)")
    count = {k: 0 for k in KINDS}
    named = []
    for kind, files in out:
        count[kind] += 1
        named.append((f"{'rot' if kind == 'rotation' else 'tr'}{count[kind]}", kind, files))
    return named


def read_sequence(files: list[str]):
    """[(H, W) uint8] of one sequence, all of one size; UserError otherwise."""
    import cv2

    if len(files) < 2:
        raise UserError(f"a sequence needs at least 2 images, got {len(files)}")
    imgs = []
    for f in files:
        im = cv2.imread(f, cv2.IMREAD_GRAYSCALE)
        if im is None:
            raise UserError(f"cannot read image {f}")
        if imgs and im.shape != imgs[0].shape:
            raise UserError(f"{f} is {im.shape[1]}×{im.shape[0]} px, {files[0]} "
                            f"{imgs[0].shape[1]}×{imgs[0].shape[0]}: one camera, one size")
        imgs.append(im)
    return imgs


def _motion_summary(name, kind, files, flow) -> dict:
    closed = [c for c in flow.curves if c.closed]
    return {"name": name, "kind": kind, "images": files, "n_curves": len(flow.curves),
            "n_closed": len(closed),
            "theta_deg": None if flow.theta is None else math.degrees(flow.theta),
            "centre": None if flow.centre is None else [float(x) for x in flow.centre]}


def run_flow(args) -> int:
    import numpy as np

    from core.errors import RaycalError
    from core.io.atomic import WriteError, atomic_write_text
    from core.selfcal import self_calibrate_flow
    from core.selfcal.flow import motion_flows
    from core.selfcal.flow_advice import motion_advice

    check_report_path(args.report)
    seqs = sequences(args)
    read, size = [], None
    try:
        for name, kind, files in seqs:
            imgs = read_sequence(files)
            h, w = imgs[0].shape
            if size is not None and (w, h) != size:
                raise UserError(f"sequence {name} is {w}×{h} px, the first {size[0]}×{size[1]}: "
                                "one camera, one size")
            size = (w, h)
            read.append((imgs, kind, name))
        motions = motion_flows(read, progress=ProgressBar("flow curves"))
        summary = [_motion_summary(n, k, f, m) for (n, k, f), m in zip(seqs, motions)]
        advice = motion_advice(motions, size)
        if advice is not None:
            print(f"{'note' if advice.suits else 'warning'}: {advice.message}")
        res = self_calibrate_flow(motions, size, progress=ProgressBar("selfcal"))
    except RaycalError as e:
        raise UserError(str(e).strip().splitlines()[0]) from None
    except np.linalg.LinAlgError as e:     # a numerically degenerate set of curves
        raise UserError(f"the solver failed on these flow curves ({e})") from None
    report = {"motion": "flow", "image_size": list(size), "sequences": summary,
              "ambiguity": res.ambiguity, "solver": res.report(), "warnings": list(res.warnings)}
    if advice is not None:
        report["advice"] = {"suits": advice.suits, "message": advice.message}
    if res.model is None:
        if args.report:
            write_report(args.report, report | {"pixels": res.pixels, "directions": res.directions})
        raise UserError(f"the motions give the rays up to an affine transform only (translations; "
                        f"{len(res.pixels)} rays, {res.report().get('path', 'curves')} path): no metric model "
                        "written" + (f"; the affine rays are in {args.report}" if args.report
                                     else "; add two rotations"))
    try:
        atomic_write_text(args.output, json.dumps(res.model.to_dict()) + "\n")
    except WriteError as e:
        raise UserError(str(e)) from None
    for m in summary:
        theta = f", Θ {m['theta_deg']:.3f}° per hop" if m["theta_deg"] is not None else ""
        print(f"{m['name']} ({m['kind']}, {len(m['images'])} images): {m['n_curves']} flow curves, "
              f"{m['n_closed']} closed{theta}")
    print(f"model written to {args.output}: {len(res.pixels)} rays, up to a global rotation")
    for wmsg in res.warnings:
        print(f"warning: {wmsg}")
    if args.report:
        write_report(args.report, report)
    return 0
