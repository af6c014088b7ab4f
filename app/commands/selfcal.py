"""``raycal selfcal IMAGES... --motion planar-radial [--centre U,V] --report r.json -o model.json``:
self-calibrate a radially symmetric camera from views of an unknown plane
(docs/algorithms.md §9).

``raycal selfcal --sequence rotation:DIR_OR_GLOB --sequence translation:… -o model.json``
(or ``IMAGES... --motion rotation|translation``): a central camera from sequences of
pure rotations and translations, through flow curves (§8; :mod:`.selfcal_flow`)."""
from __future__ import annotations

import argparse
import json

from app.cli import UserError
from app.commands.common import ProgressBar, write_report

MOTIONS = ("planar-radial", "rotation", "translation", "mixed")


def register(sub) -> None:
    p = sub.add_parser("selfcal", help="self-calibrate without a target: views of an unknown "
                       "plane, or sequences of pure rotations and translations")
    p.add_argument("images", nargs="*", help="planar-radial: two or more images of one plane; "
                   "rotation / translation: the images of one such motion, in order")
    p.add_argument("--motion", choices=MOTIONS, default=None,
                   help="planar-radial (default without --sequence): radially symmetric camera, "
                        "views of a plane (docs/algorithms.md §9); rotation / translation: IMAGES "
                        "are one sequence of that motion; mixed: the --sequence options only "
                        "(flow curves, §8)")
    p.add_argument("--sequence", action="append", metavar="KIND:DIR_OR_GLOB",
                   help="one motion's image sequence, KIND rotation or translation (repeatable; "
                        "quote a glob); flow-curve self-calibration")
    p.add_argument("--kind", choices=("central", "noncentral"), default="central")
    p.add_argument("--centre", help="distortion centre U,V px (default: searched from the image centre)")
    p.add_argument("--focal", type=float, help="central scale: focal length px near the centre "
                   "(default: half the image width)")
    p.add_argument("--step", type=float, default=6.0, help="dense-match grid pitch, px")
    p.add_argument("--ring-width", type=float, default=2.0, help="distortion-circle width, px")
    p.add_argument("--centre-score", choices=("auto", "transfer", "azimuth"), default="auto",
                   help="the distortion-centre search's score: transfer (central: the whole model's "
                        "transfer error per candidate), azimuth (eq. 10.2, the thesis's; biased on "
                        "partial views) or auto (transfer for --kind central, azimuth for "
                        "noncentral; docs/algorithms.md §9.4)")
    p.add_argument("--refine", action=argparse.BooleanOptionalAction, default=True,
                   help="central: the output is the joint refinement of the centre and the profile on "
                        "every match after the factorisation (default; --no-refine: the factorisation's "
                        "profile)")
    p.add_argument("--report", help="write the JSON report here")
    p.add_argument("-o", "--output", required=True, help="the model JSON")
    p.set_defaults(func=run)


def _centre(text: str):
    try:
        u, v = (float(x) for x in text.split(","))
    except ValueError:
        raise UserError(f"--centre must be U,V in pixels, got {text!r}") from None
    return (u, v)


def run(args) -> int:
    import cv2
    import numpy as np

    from core.errors import RaycalError
    from core.io.atomic import WriteError, atomic_write_text
    from core.selfcal import RadialOptions, profile_model, self_calibrate_radial
    from core.selfcal.radial_matching import dense_pair

    if args.sequence and args.motion == "planar-radial":
        raise UserError("--sequence is for flow-curve self-calibration, not --motion planar-radial")
    if args.sequence or args.motion in ("rotation", "translation", "mixed"):
        from app.commands.selfcal_flow import run_flow
        return run_flow(args)
    if len(args.images) < 2:
        raise UserError("self-calibration needs at least two images")
    imgs = []
    for path in args.images:
        im = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if im is None:
            raise UserError(f"cannot read image {path}")
        imgs.append(im)
    h, w = imgs[0].shape
    centre = _centre(args.centre) if args.centre else None
    try:
        pairs = [dense_pair(imgs[0], im, step=args.step) for im in imgs[1:]]
        opts = RadialOptions(kind=args.kind, ring_width=args.ring_width, refine=args.refine,
                             centre_score=args.centre_score)
        res = self_calibrate_radial(pairs, (w, h), opts, centre=centre, progress=ProgressBar("selfcal"))
        focal = args.focal if args.focal else w / 2.0
        model = profile_model(res.fit.profile, res.fit.centre, (w, h),
                              focal_px=focal if args.kind == "central" else None)
    except RaycalError as e:
        raise UserError(str(e)) from None
    try:
        atomic_write_text(args.output, json.dumps(model.to_dict()) + "\n")
    except WriteError as e:
        raise UserError(str(e)) from None
    fit = res.fit
    s = fit.singular_values
    sg = res.centre_sigma
    pm = f" ± ({sg[0]:.2f}, {sg[1]:.2f})" if sg is not None else ""
    print(f"distortion centre: ({fit.centre[0]:.2f}, {fit.centre[1]:.2f}){pm} px; "
          f"{len(fit.profile.radii_px)} circles; K singular values s2/s1 = {s[1] / s[0]:.3g}; "
          f"azimuth RMS {fit.rms_px:.3f} px")
    for wmsg in res.warnings:
        print(f"warning: {wmsg}")
    if args.report:
        report = {
            "model": model.name, "kind": model.kind, "motion": "planar-radial",
            "images": list(args.images), "centre": fit.centre, "centre_given": centre is not None,
            "centre_sigma_px": res.centre_sigma,
            "centre_score": opts.search_score,
            "focal_px": focal if args.kind == "central" else None,
            "radii_px": fit.profile.radii_px, "theta_rad": fit.profile.theta, "r": fit.profile.r,
            "d": fit.profile.d,
            "singular_values": s, "score_px": fit.score, "rms_px": fit.rms_px,
            "transfer_px": fit.transfer_px,
            "refined": fit.refinement is not None,
            "n_matches": [len(p.first) + len(p.back_first) for p in pairs],
            "search": None if res.search is None else {
                "centres": res.search.centres, "scores": res.search.scores,
                "converged": res.search.converged},
            "warnings": list(res.warnings),
        }
        write_report(args.report, {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
                                   for k, v in report.items()})
    return 0
