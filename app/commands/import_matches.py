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


def read_matches(csv, size=None):
    """The MatchSet of correspondences file ``csv`` and a note (or None) when its image
    size was not given (``size`` (W, H) px) and is taken as the smallest holding every
    pixel; :class:`UserError` with a one-line reason on bad input."""
    import numpy as np

    from core.io.correspondences import CorrespondenceError, read_correspondences
    from core.limits import LimitError, check_image_size

    try:
        ms = read_correspondences(csv, image_size=size)
    except CorrespondenceError as e:
        raise UserError(str(e)) from None
    if ms.image_size is not None or not ms.images:
        return ms, None
    pix = np.concatenate([im.pixels for im in ms.images.values() if len(im)])
    if (pix < -0.5).any():
        raise UserError(f"{csv}: negative pixels (min u {pix[:, 0].min():g}, min v "
                        f"{pix[:, 1].min():g}): every pixel must lie in the image "
                        "rectangle, which starts at -0.5")
    top = pix.max(axis=0)
    ms.image_size = (max(1, int(np.ceil(top[0] + 0.5))), max(1, int(np.ceil(top[1] + 0.5))))
    try:
        check_image_size(ms.image_size, "the image size implied by the pixels")
    except LimitError as e:
        raise UserError(f"{csv}: {e}; pass --size") from None
    return ms, (f"image size not given: using {ms.image_size[0]}x{ms.image_size[1]}, the "
                "smallest holding every pixel (pass --size for the real one)")


def run(args) -> int:
    from core.io.session import Session, SessionError, save_session

    refuse_existing(args.output, args.force)
    ms, note = read_matches(args.csv, parse_size(args.size) if args.size else None)
    if note:
        print(note)
    try:
        folder = save_session(args.output, Session(matches=ms), overwrite=args.force)
    except SessionError as e:
        raise UserError(str(e)) from None
    print(f"{len(ms)} images, {ms.n_observations()} observations; session written to {folder}")
    return 0
