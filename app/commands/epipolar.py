"""``raycal epipolar PAIR.csv --cameras para,persp [--ransac] --report r.json``.

Estimates the lifted fundamental matrix of a matched pair of (possibly different)
cameras from a CSV with header ``u1,v1,u2,v2`` (pixels of image 1 and image 2), prints
the residuals (distances to the epipolar curves, px) and whatever calibration the pair
determines:

* para · para with ``--same-camera``: the shared para intrinsics (r, x0, y0);
* a para view with ``--centre X0,Y0`` (mirror-rim fit): its radius r;
* persp · para with ``--para R,X0,Y0`` and ``--principal CX,CY``: the perspective focal length;
* para · division with ``--distortion-centre CX,CY``: ξ_d and the corner displacement;
* otherwise the para intrinsics are reported as undetermined, with the reason.
"""
from __future__ import annotations

import numpy as np

from app.cli import UserError
from app.commands.common import write_report

KINDS = ("persp", "affine", "para", "para6", "division", "division6", "hyper")


def register(sub) -> None:
    p = sub.add_parser("epipolar", help="lifted fundamental matrix of a mixed camera pair",
                       description=__doc__.split("\n\n")[1])
    p.add_argument("pair", help="CSV with header u1,v1,u2,v2 (one correspondence per row)")
    p.add_argument("--cameras", required=True,
                   help=f"KIND1,KIND2 with KIND in {', '.join(KINDS)} (image 1, image 2)")
    p.add_argument("--ransac", action="store_true", help="robust estimation (LO-RANSAC)")
    p.add_argument("--threshold", type=float, default=1.0,
                   help="RANSAC inlier threshold on the epipolar distance, px (default 1)")
    p.add_argument("--seed", type=int, default=0, help="RANSAC random seed (default 0)")
    p.add_argument("--report", help="write a JSON report here")
    p.add_argument("--para", help="known para intrinsics R,X0,Y0 (px) for calibration transfer")
    p.add_argument("--principal", help="perspective principal point CX,CY (px) for the focal")
    p.add_argument("--centre", help="known para image centre X0,Y0 (px), e.g. a mirror-rim fit")
    p.add_argument("--same-camera", action="store_true",
                   help="both para views are the same camera (shared intrinsics)")
    p.add_argument("--distortion-centre", help="division view: distortion centre CX,CY (px)")
    p.add_argument("--image-size", help="division view image size WxH, for the corner distortion")
    p.set_defaults(func=run)


def _floats(text: str, n: int, what: str) -> list[float]:
    try:
        vals = [float(x) for x in text.replace("x", ",").split(",")]
    except ValueError:
        vals = []
    if len(vals) != n or not all(np.isfinite(vals)):
        raise UserError(f"{what} must be {n} numbers separated by commas, got {text!r}")
    return vals


def _check_options(args) -> None:
    """Every numeric option is checked before the work, whether or not the camera pair
    uses it: a typo is a one-line error, never silently ignored."""
    import math

    from app.commands.common import check_report_path, parse_size

    if not (math.isfinite(args.threshold) and args.threshold > 0):
        raise UserError("--threshold must be positive")
    if args.para:
        r, _, _ = _floats(args.para, 3, "--para")
        if not r > 0:
            raise UserError(f"--para: the radius R must be positive, got {args.para!r}")
    if args.principal:
        _floats(args.principal, 2, "--principal")
    if args.centre:
        _floats(args.centre, 2, "--centre")
    if args.distortion_centre:
        _floats(args.distortion_centre, 2, "--distortion-centre")
    if args.image_size:
        parse_size(args.image_size, "--image-size")
    check_report_path(args.report)


def _calibration(args, est, px1, px2) -> dict:
    from core import epipolar as ep

    spec = est.fundamental.spec
    F = est.fundamental.F
    kinds = (spec.kind1, spec.kind2)
    inl = est.inliers
    out: dict = {}
    if "para" in kinds and kinds != ("para", "para"):
        side = "left" if spec.kind1 == "para" else "right"
        other = spec.kind2 if side == "left" else spec.kind1
        if other == "division" and args.distortion_centre:
            c = _floats(args.distortion_centre, 2, "--distortion-centre")
            p_para, p_div = (px1, px2) if side == "left" else (px2, px1)
            res = ep.para_division_two_step(p_para[inl], p_div[inl], c)
            out["xi_d"] = res.xi_d
            out["undistorted_epipole"] = res.epipole.tolist()
            if args.image_size:
                w, h = _floats(args.image_size, 2, "--image-size")
                out["corner_distortion_px"] = res.corner_displacement((w, h))
        if args.centre:
            x0, y0 = _floats(args.centre, 2, "--centre")
            out["para"] = _refusable(lambda: ep.para_from_fundamental_and_centre(F, side, x0, y0).to_dict())
        else:
            out["para"] = {"refused": ep.selfcal.ONE_F_REASON}
        if other == "persp" and args.para:
            r, x0, y0 = _floats(args.para, 3, "--para")
            if args.principal:
                cx, cy = _floats(args.principal, 2, "--principal")
                Kk = np.array([[1.0, 0, cx], [0, 1.0, cy], [0, 0, 1.0]])
                out["focal_px"] = _refusable(lambda: ep.focal_from_para(
                    F, ep.ParaIntrinsics(r, x0, y0), Kk, para_side=side))
            else:
                out["focal_px"] = {"refused": "give --principal CX,CY (the known part of K)"}
    if kinds == ("para", "para"):
        if args.same_camera:
            out["para"] = _refusable(lambda: ep.para_from_same_camera(F).to_dict())
        else:
            out["para"] = {"refused": "two different para cameras: " + ep.selfcal.ONE_F_REASON
                           + " (pass --same-camera if both views share one camera)"}
    return out


def _refusable(fn):
    from core.epipolar import EpipolarError

    try:
        return fn()
    except EpipolarError as e:
        return {"refused": str(e)}


def run(args) -> int:
    from core import epipolar as ep
    from core.epipolar.pairfile import PairFileError, read_pairs

    parts = [k.strip() for k in args.cameras.split(",")]
    if len(parts) != 2 or any(k not in KINDS for k in parts):
        raise UserError(f"--cameras must be two of {', '.join(KINDS)}, e.g. para,persp; "
                        f"got {args.cameras!r}")
    _check_options(args)
    try:
        pairs, _planes = read_pairs(args.pair)
    except PairFileError as e:
        raise UserError(str(e)) from None
    px1, px2 = pairs[:, :2], pairs[:, 2:]
    try:
        est = ep.estimate_pair(px1, px2, tuple(parts), ransac=args.ransac,
                               threshold=args.threshold, seed=args.seed)
        calib = _calibration(args, est, px1, px2)
    except ep.EpipolarError as e:
        raise UserError(str(e)) from None
    s = est.summary()
    print(f"pair {s['pair']}: F {s['shape'][0]}x{s['shape'][1]}, rank {s['rank']}, "
          f"{s['n_inliers']}/{s['n']} inliers" + (f" after {s['iterations']} RANSAC iterations"
                                                   if args.ransac else ""))
    print(f"epipolar distance (px): rms {s['rms_px']:.4g}, median {s['median_px']:.4g}, "
          f"max {s['max_px']:.4g}; image 1 rms {s['rms_image1_px']:.4g}, "
          f"image 2 rms {s['rms_image2_px']:.4g}")
    for i in (1, 2):
        e = s[f"epipoles{i}"]
        print(f"epipoles image {i}: " + ("; ".join(f"({u:.2f}, {v:.2f})" for u, v in e)
                                           if e else "at infinity"))
    for key, val in calib.items():
        if isinstance(val, dict) and "refused" in val:
            print(f"{key}: not determined: {val['refused']}")
        elif isinstance(val, dict):
            print(f"{key}: " + ", ".join(f"{k} = {v:.6g}" for k, v in val.items()))
        elif isinstance(val, list):
            print(f"{key}: ({val[0]:.2f}, {val[1]:.2f})")
        else:
            print(f"{key}: {val:.6g}")
    if args.report:
        report = dict(s, cameras=parts, ransac=bool(args.ransac), threshold=args.threshold,
                      inliers=est.inliers.tolist(), residuals_px=est.residuals.tolist(),
                      calibration=calib)
        write_report(args.report, report)      # atomic; NaN and inf become null
    return 0
