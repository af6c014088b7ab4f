"""``raycal import-matches FILE.csv -o S.raycal``: a session from a correspondences CSV."""
from __future__ import annotations

from app.cli import UserError
from app.commands.common import parse_size, refuse_existing


def register(sub) -> None:
    p = sub.add_parser("import-matches",
                       help="build a session from a correspondences CSV (image,u,v,X,Y,Z[,point_id])")
    p.add_argument("csv", metavar="FILE.csv", help="correspondences CSV")
    p.add_argument("-o", "--output", required=True, metavar="S.raycal", help="session to write")
    p.add_argument("--force", action="store_true",
                   help="replace an existing session at S.raycal (its calibrations are lost)")
    p.add_argument("--size", metavar="WxH",
                   help="image size in pixels (needed by the parametric models); default: "
                        "the smallest size holding every pixel")
    p.set_defaults(func=run)


def run(args) -> int:
    from core.io.correspondences import CorrespondenceError, read_correspondences
    from core.io.session import Session, SessionError, save_session

    refuse_existing(args.output, args.force)
    try:
        ms = read_correspondences(args.csv)
    except CorrespondenceError as e:
        raise UserError(str(e)) from None
    if args.size:
        ms.image_size = parse_size(args.size)
    elif ms.image_size is None and ms.images:
        import numpy as np

        top = np.max([im.pixels.max(axis=0) for im in ms.images.values() if len(im)], axis=0)
        ms.image_size = (int(np.ceil(top[0] + 0.5)), int(np.ceil(top[1] + 0.5)))
        print(f"image size not given: using {ms.image_size[0]}x{ms.image_size[1]}, the smallest "
              "holding every pixel (pass --size for the real one)")
    try:
        folder = save_session(args.output, Session(matches=ms), overwrite=args.force)
    except SessionError as e:
        raise UserError(str(e)) from None
    print(f"{len(ms)} images, {ms.n_observations()} observations; session written to {folder}")
    return 0
