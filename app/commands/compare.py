"""``raycal compare S [--report r.json]``: fit every applicable model, print the table."""
from __future__ import annotations

from app.cli import UserError
from app.commands.calibrate import REPORT_COLUMNS
from app.commands.common import (ProgressBar, check_report_path, format_table, open_session,
                                 update_session_or_fail, write_report)


def register(sub) -> None:
    p = sub.add_parser("compare", help="fit every applicable model and compare them")
    p.add_argument("session", help="a NAME.raycal session")
    p.add_argument("--report", help="write the comparison JSON here")
    p.add_argument("--models", help="comma-separated subset of the models")
    p.set_defaults(func=run)


def run(args) -> int:
    from core.calib.names import MODELS
    from core.calib.compare import compare_models

    check_report_path(args.report)
    session = open_session(args.session)
    if not session.matches.accepted():
        raise UserError(f"session {args.session} has no accepted image with points")
    models = None
    if args.models:
        models = tuple(m.strip() for m in args.models.split(","))
        bad = [m for m in models if m not in MODELS]
        if bad:
            raise UserError(f"unknown model(s) {', '.join(bad)}; choose from {', '.join(MODELS)}")
    cmp = compare_models(session.matches, models, progress=ProgressBar("compare"))
    if not cmp.rows:
        reasons = "; ".join(f"{k}: {v}" for k, v in cmp.failed.items())
        raise UserError(f"no model could be calibrated ({reasons})")
    rows = [dict(r, model=r["model"] + (" ★" if r["model"] == cmp.recommended else ""))
            for r in cmp.rows]
    print(format_table(rows, REPORT_COLUMNS))
    for name, why in cmp.failed.items():
        print(f"{name}: failed: {why}")
    for r in cmp.rows:
        for w in r["warnings"]:
            if w.startswith("overfits"):
                print(f"{r['model']}: warning: {w}")
    print(f"recommended: {cmp.recommended} — {cmp.reason}")
    def add(s):  # to the session as it is on disk now, under its lock
        if not s.matches.same_as(session.matches):
            raise UserError(f"the matches of session {args.session} changed while comparing; "
                            "the calibrations are not stored (run compare again)")
        for name, calib in cmp.calibrations.items():
            s.calibrations[name] = calib.to_dict()
        settings = s.settings if isinstance(s.settings, dict) else {}
        user_keeps = settings.get("chosen_by", "user") == "user" and s.chosen in s.calibrations
        if cmp.recommended and not user_keeps:  # the model in use: app.state's rule
            s.chosen = cmp.recommended
            s.settings = {**settings, "chosen_by": "recommended"}
    update_session_or_fail(args.session, add)
    if args.report:
        write_report(args.report, cmp.to_dict())
    return 0
