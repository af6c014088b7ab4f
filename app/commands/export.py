"""``raycal export S --rays out.npz|out.csv [--frame grid:0|camera] [--dense]``
and ``--model out.json|out.yaml|cameras.txt [--convert pinhole|fisheye|unified]``.

Ray tables and model files of a session's calibration (ARCHITECTURE.md → Files).
``--convert`` first fits a parametric model to the calibrated one (any model,
generic included) and prints what the conversion costs (fit RMS and max in px).
"""
from __future__ import annotations

import sys

from app.cli import UserError
from app.commands.common import ProgressBar, open_session


def register(sub) -> None:
    p = sub.add_parser("export", help="export the calibrated rays or the model")
    p.add_argument("session", help="a NAME.raycal session")
    p.add_argument("--calibration", metavar="NAME",
                   help="which calibration of the session (default: the chosen one)")
    p.add_argument("--rays", metavar="FILE", help="ray table: FILE.npz or FILE.csv")
    p.add_argument("--frame", metavar="FRAME",
                   help="frame of the ray table: grid:K (K-th posed target) or camera "
                        "(default: the calibration's own frame)")
    p.add_argument("--dense", action="store_true",
                   help="add per-pixel ray maps (NaN outside the calibrated area)")
    p.add_argument("--model", metavar="FILE",
                   help="model file: FILE.json (any model), FILE.yaml (OpenCV, pinhole or "
                        "fisheye) or cameras.txt (COLMAP, pinhole or fisheye)")
    p.add_argument("--convert", choices=("pinhole", "fisheye", "unified"),
                   help="fit this parametric model to the calibration before --model")
    p.set_defaults(func=run)


def pick_calibration(session, name: str | None, path):
    """The session's calibration ``name`` (default: chosen, or the only one)."""
    from core.calib.result import Calibration
    from core.errors import RaycalError

    cals = session.calibrations
    if not cals:
        raise UserError(f"session {path} has no calibration; run raycal calibrate first")
    if name is None:
        name = session.chosen if session.chosen in cals else (next(iter(cals)) if len(cals) == 1
                                                               else None)
        if name is None:
            raise UserError(f"session {path} has several calibrations "
                            f"({', '.join(cals)}); choose one with --calibration")
    if name not in cals:
        raise UserError(f"session {path} has no calibration {name!r}; it has {', '.join(cals)}")
    try:
        return name, Calibration.from_dict(cals[name])
    except (RaycalError, KeyError, TypeError, ValueError, AttributeError, IndexError) as e:
        why = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise UserError(f"calibration {name!r} cannot be read: {why}") from None


def run(args) -> int:
    if not args.rays and not args.model:
        raise UserError("nothing to export: give --rays FILE and/or --model FILE")
    if args.convert and not args.model:
        raise UserError("--convert needs --model FILE to write the converted model to")
    session = open_session(args.session)
    name, cal = pick_calibration(session, args.calibration, args.session)
    if args.rays:
        export_rays(cal, args.rays, args.frame, args.dense)
    if args.model:
        export_model(cal, args.model, args.convert)
    return 0


def export_rays(cal, path, frame, dense) -> None:
    from core.io.atomic import WriteError
    from core.io.raytable import RayTableError, ray_table, save_ray_table

    try:
        table = ray_table(cal, frame=frame, dense=dense)
        save_ray_table(path, table)
    except (RayTableError, WriteError) as e:
        raise UserError(str(e)) from None
    print(f"wrote {len(table['pixels'])} rays ({table['kind']}, frame {table['frame']}"
          f"{', dense maps' if dense else ''}) to {path}")


def export_model(cal, path, convert) -> None:
    from core.convert import ConversionError, convert_model
    from core.io.atomic import WriteError
    from core.io.model_io import ModelFileError, save_model

    model = cal.model
    if convert:
        try:
            conv = convert_model(model, convert, progress=ProgressBar(f"convert to {convert}"))
        except ConversionError as e:
            raise UserError(str(e)) from None
        print(conv.summary())
        for w in conv.warnings:
            print(f"warning: {w}", file=sys.stderr)
        model = conv.model
    try:
        save_model(path, model)
    except ModelFileError as e:
        hint = "" if convert else " (e.g. --convert fisheye)"
        raise UserError(f"{e}{hint}") from None
    except WriteError as e:
        raise UserError(str(e)) from None
    print(f"wrote the {model.name} model to {path}")
