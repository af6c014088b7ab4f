"""``raycal import-matches FILE.csv -o S.raycal``: a session from a correspondences CSV."""
from __future__ import annotations

from app.cli import UserError


def register(sub) -> None:
    p = sub.add_parser("import-matches",
                       help="build a session from a correspondences CSV (image,u,v,X,Y,Z[,point_id])")
    p.add_argument("csv", metavar="FILE.csv", help="correspondences CSV")
    p.add_argument("-o", "--output", required=True, metavar="S.raycal", help="session to write")
    p.set_defaults(func=run)


def run(args) -> int:
    from core.io.correspondences import CorrespondenceError, read_correspondences
    from core.io.session import Session, SessionError, save_session

    try:
        ms = read_correspondences(args.csv)
    except CorrespondenceError as e:
        raise UserError(str(e)) from None
    try:
        folder = save_session(args.output, Session(matches=ms))
    except SessionError as e:
        raise UserError(str(e)) from None
    print(f"{len(ms)} images, {ms.n_observations()} observations; session written to {folder}")
    return 0
