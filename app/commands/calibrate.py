"""``raycal calibrate S --model MODEL [--report r.json]``: fit one model, store it in S."""
from __future__ import annotations

import sys

from app.cli import UserError
from app.commands.common import (ProgressBar, format_table, open_session,
                                 save_session_or_fail, write_report)

REPORT_COLUMNS = [("model", "model", "s"), ("kind", "kind", "s"), ("rms_px", "RMS px", ".3f"),
                  ("median_px", "median px", ".3f"), ("p95_px", "p95 px", ".3f"),
                  ("max_px", "max px", ".3f"), ("ray_point_rms", "ray–point RMS", ".4g"),
                  ("cv_rms_px", "CV RMS px", ".3f"),
                  ("cv_common_rms_px", "CV common px", ".3f"), ("n_images", "images", "d"),
                  ("n_observations", "obs", "d"), ("n_params", "params", "d"),
                  ("time_s", "time s", ".2f")]


def register(sub) -> None:
    from core.calib.compare import MODELS

    p = sub.add_parser("calibrate", help="calibrate one model and store it in the session")
    p.add_argument("session", help="a NAME.raycal session")
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--report", help="write the model's report JSON here")
    p.add_argument("--robust", action="store_true", help="robust loss for parametric models (generic ones are always robust)")
    p.add_argument("--no-cv", action="store_true", help="skip the cross-validation")
    p.set_defaults(func=run)


def run(args) -> int:
    from core.calib.compare import calibrate, cross_validate, model_report
    from core.errors import RaycalError

    session = open_session(args.session)
    ms = session.matches
    if not ms.accepted():
        raise UserError(f"session {args.session} has no accepted image with points")
    try:
        calib = calibrate(ms, args.model, robust=args.robust or None,
                          progress=ProgressBar(f"calibrate {args.model}"))
        cv = None if args.no_cv else cross_validate(
            ms, args.model, init=calib, progress=ProgressBar("cross-validation"))
    except RaycalError as e:
        raise UserError(str(e).splitlines()[0]) from None
    report = model_report(args.model, calib, cv)
    session.calibrations[args.model] = calib.to_dict()
    session.chosen = session.chosen or args.model
    save_session_or_fail(args.session, session)
    print(format_table([report], REPORT_COLUMNS))
    for w in report["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    if args.report:
        write_report(args.report, {"models": [report]})
    return 0
