"""``raycal calibrate S --model MODEL [--report r.json]``: fit one model, store it in S."""
from __future__ import annotations

import sys

from app.cli import UserError
from app.commands.common import (ProgressBar, check_report_path, format_table, open_session,
                                 update_session_or_fail, write_report)

REPORT_COLUMNS = [("model", "model", "s"), ("kind", "kind", "s"), ("rms_px", "RMS px", ".3f"),
                  ("median_px", "median px", ".3f"), ("p95_px", "p95 px", ".3f"),
                  ("max_px", "max px", ".3f"), ("ray_point_rms", "ray–point RMS", ".4g"),
                  ("cv_rms_px", "CV RMS px", ".3f"), ("cv_coverage", "CV coverage", ".1%"),
                  ("cv_failed_folds", "failed folds", "d"), ("n_images", "images", "d"),
                  ("n_observations", "obs", "d"), ("n_params", "params", "d"),
                  ("time_s", "time s", ".2f")]


def register(sub) -> None:
    from core.calib.names import MODELS

    p = sub.add_parser("calibrate", help="calibrate one model and store it in the session")
    p.add_argument("session", help="a NAME.raycal session")
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--report", help="write the model's report JSON here")
    p.add_argument("--robust", action="store_true", help="robust loss for parametric models (generic ones are always robust)")
    p.add_argument("--no-cv", action="store_true", help="skip the cross-validation")
    p.set_defaults(func=run)


def cv_summary(cv: dict) -> dict:
    """What a session keeps of a cross-validation (the per-observation errors are not)."""
    return {k: cv[k] for k in ("cv_rms_px", "cv_coverage", "cv_penalty_px", "n_test",
                               "n_unpredicted", "n_unsupported", "failed_folds") if k in cv}


def store_calibration(path, name: str, calib, matches) -> str:
    """Add ``calib`` as ``name`` to the session as it is on disk now (under its lock);
    returns the id that marks this fit. Refused when the session's matches are no longer
    the ones the fit used (another command replaced them meanwhile)."""
    import uuid

    fit_id = uuid.uuid4().hex

    def add(s):
        if not s.matches.same_as(matches):
            raise UserError(f"the matches of session {path} changed while {name} was being "
                            "calibrated; the calibration is not stored (run calibrate again)")
        d = calib.to_dict()
        d["fit_id"] = fit_id
        s.calibrations[name] = d
        if s.chosen not in s.calibrations:     # none in use: this one (app.state's rule)
            s.chosen = name
            s.settings = {**(s.settings if isinstance(s.settings, dict) else {}),
                          "chosen_by": "first"}
    update_session_or_fail(path, add)
    return fit_id


def store_cv(path, name: str, fit_id: str, cv: dict) -> bool:
    """Add the cross-validation to the stored fit ``fit_id``; False when that fit was
    replaced meanwhile (another calibrate of the same model)."""
    def add(s):
        d = s.calibrations.get(name)
        if not isinstance(d, dict) or d.get("fit_id") != fit_id:
            return False
        d["cv"] = cv_summary(cv)
        return True
    return update_session_or_fail(path, add)


def run(args) -> int:
    from core.calib.compare import calibrate, cross_validate, model_report
    from core.errors import RaycalError

    check_report_path(args.report)
    session = open_session(args.session)
    ms = session.matches
    if not ms.accepted():
        raise UserError(f"session {args.session} has no accepted image with points")
    try:
        calib = calibrate(ms, args.model, robust=args.robust or None,
                          progress=ProgressBar(f"calibrate {args.model}"))
    except RaycalError as e:
        raise UserError(str(e).splitlines()[0]) from None
    # the fit is stored before the cross-validation: a cancel or timeout there keeps it
    fit_id = store_calibration(args.session, args.model, calib, ms)
    cv = None
    if not args.no_cv:
        try:
            cv = cross_validate(ms, args.model, progress=ProgressBar("cross-validation"))
        except RaycalError as e:
            raise UserError(f"the {args.model} fit is stored, its cross-validation failed: "
                            f"{str(e).splitlines()[0]}") from None
        except KeyboardInterrupt:
            print(f"raycal calibrate: the {args.model} fit is stored without its "
                  "cross-validation", file=sys.stderr)
            raise
        if not store_cv(args.session, args.model, fit_id, cv):
            print(f"warning: the {args.model} calibration of {args.session} was replaced while "
                  "cross-validating; its cross-validation is not stored", file=sys.stderr)
    report = model_report(args.model, calib, cv)
    print(format_table([report], REPORT_COLUMNS))
    for w in report["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    if args.report:
        write_report(args.report, {"models": [report]})
    return 0
