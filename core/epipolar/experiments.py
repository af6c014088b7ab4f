"""The papers' experiments (docs/epipolar.md §6) as synthetic single trials (benchmarks, tests).

Each ``*_trial`` draws one synthetic instance with Gaussian pixel noise ``sigma`` on both
images and returns plain numbers; ``benchmarks/mixed_epipolar.py`` aggregates medians.

* S-1 :func:`s1_trial` — 3×4 persp · para F from 20 points; residual, circles through epipoles.
* S-2 :func:`s2_trial` — para self-calibration from a 7-point plane homography.
* S-3 :func:`s3_trial` — perspective focal length from F and the calibrated para camera.
* B-1 :func:`table1_null_dims` — dimension of null(Ψ) with both views 6-lifted ([B] Table 1).
* B-2 :func:`b2_trial` — para + division, RANSAC two-step, distortion at the image corner.
"""
from __future__ import annotations

import numpy as np

from .cameras import Division, Para, Perspective, Unified
from .curves import distance_to_circles, epipolar_curve, epipolar_residuals, epipoles
from .errors import EpipolarError
from .estimate import design_matrix, estimate_fundamental
from .fundamental import fundamental_from_cameras
from .homography import estimate_homography
from .lifting import lift
from .radial import para_division_two_step
from .selfcal import ParaIntrinsics, para_from_homography
from .synthetic import add_noise, demo_cameras, look_at, rotation, sample_scene
from .transfer import focal_from_para

PARA_TRUE = ParaIntrinsics(230.0, 512.0, 384.0)


def _s_cameras():
    cams = demo_cameras()
    return cams["persp"], cams["para"]


def s1_trial(sigma: float, rng: np.random.Generator, n: int = 20) -> dict:
    """S-1: residual rms (px) of the estimated F on its points, distance (px) of the true
    para epipoles to the estimated epipolar circles (farther epipole; max and median over
    the 20 circles)."""
    persp, para = _s_cameras()
    _, (pp, pc) = sample_scene([persp, para], n, rng)
    qp, qc = add_noise(pp, sigma, rng), add_noise(pc, sigma, rng)
    fund = estimate_fundamental(qp, qc, "persp", "para")
    e = epipolar_residuals(fund, qp, qc)[2]
    true_epi = epipoles(fundamental_from_cameras(persp, para), 2)
    dist = []
    for q in qp:
        coeff = epipolar_curve(fund, q, source=1).coeffs
        dist.append(float(np.nanmax(distance_to_circles(true_epi, np.tile(coeff, (len(true_epi), 1))))))
    return {"rms_px": float(np.sqrt(np.mean(e ** 2))), "epipole_to_circles_px": float(np.max(dist)),
            "epipole_to_circles_median_px": float(np.median(dist)), "n_epipoles": len(true_epi)}


def _wall_points(persp, para, n, rng):
    """n points of a wall plane (normal roughly towards the cameras) seen by both."""
    nrm = np.array([0.15, -0.1, -1.0])
    nrm /= np.linalg.norm(nrm)
    d = 4.0  # n·X + d = 0
    pts = []
    while sum(len(p) for p in pts) < n:
        px = rng.uniform([20, 20], [620, 460], (8 * n, 2))
        o, dr = persp.rays(px)
        lam = -(o @ nrm + d) / (dr @ nrm)
        X = o + lam[:, None] * dr
        ok = (lam > 0) & para.in_image(para.project(X))
        pts.append(X[ok])
    return np.vstack(pts)[:n]


def s2_trial(sigma: float, rng: np.random.Generator, n: int = 7) -> dict:
    """S-2: relative errors (%) and pixel errors of (x0, y0, r) from a 7-point homography;
    ``failed`` when r² ≤ 0."""
    persp, para = _s_cameras()
    X = _wall_points(persp, para, n, rng)
    qc = add_noise(para.project(X), sigma, rng)
    qp = add_noise(persp.project(X), sigma, rng)
    H = estimate_homography(qc, qp, "sturm4")
    try:
        got = para_from_homography(H)
    except EpipolarError:
        return {"failed": True}
    t = PARA_TRUE
    return {"failed": False,
            "x0_pct": 100 * abs(got.x0 - t.x0) / t.x0, "y0_pct": 100 * abs(got.y0 - t.y0) / t.y0,
            "r_pct": 100 * abs(got.r - t.r) / t.r,
            "x0_px": abs(got.x0 - t.x0), "y0_px": abs(got.y0 - t.y0), "r_px": abs(got.r - t.r)}


def s3_trial(sigma: float, rng: np.random.Generator, n: int = 20) -> dict:
    """S-3: |Δf|/f (%) of the perspective focal from a 20-point F and the calibrated para,
    with the Sampson-refined F (``f_pct``) and the papers' linear F (``f_pct_linear``);
    NaN and ``failed`` when the radicand is negative."""
    persp, para = _s_cameras()
    _, (pp, pc) = sample_scene([persp, para], n, rng)
    qp, qc = add_noise(pp, sigma, rng), add_noise(pc, sigma, rng)
    Kk = np.array([[1.0, 0, persp.K[0, 2]], [0, 1.0, persp.K[1, 2]], [0, 0, 1.0]])
    out = {}
    for key, refine in (("f_pct", True), ("f_pct_linear", False)):
        F = estimate_fundamental(qp, qc, "persp", "para", refine=refine).F
        try:
            f = focal_from_para(F, PARA_TRUE, Kk)
            out[key] = 100 * abs(f - persp.K[0, 0]) / persp.K[0, 0]
        except EpipolarError:
            out[key] = np.nan
    out["failed"] = bool(np.isnan(out["f_pct"]))
    out["failed_linear"] = bool(np.isnan(out["f_pct_linear"]))
    return out


B2_SIZE = (1280, 853)
B2_XI = -2.6927e-7


def b2_cameras():
    cams = demo_cameras()
    c = np.array([-1.5, -0.6, 0.8])
    div = Division(K=np.diag([500.0, 500.0, 1.0]), xi_d=B2_XI, cx=639.5, cy=426.0,
                   R=look_at(c, np.array([0.0, 0.0, 3.0])), center=c, image_size=B2_SIZE)
    return cams["para"], div


def b2_trial(sigma: float, rng: np.random.Generator, n_in: int = 54, n_out: int = 47,
             threshold: float | None = None) -> dict:
    """B-2: para + division, LO-RANSAC + two-step; corner displacement (px), inliers kept."""
    para, div = b2_cameras()
    _, (pa, pd) = sample_scene([para, div], n_in, rng, ref=1)
    qa, qd = add_noise(pa, sigma, rng), add_noise(pd, sigma, rng)
    oa = rng.uniform([0, 0], [1023, 767], (n_out, 2))
    od = rng.uniform([0, 0], [B2_SIZE[0] - 1, B2_SIZE[1] - 1], (n_out, 2))
    A, D = np.vstack([qa, oa]), np.vstack([qd, od])
    thr = threshold if threshold is not None else (3 * sigma if sigma > 0 else 1e-6)
    try:
        res = para_division_two_step(A, D, (div.cx, div.cy), ransac=True, threshold=thr,
                                     seed=int(rng.integers(1 << 30)), max_iterations=100000)
    except EpipolarError:
        return {"failed": True}
    return {"failed": False, "corner_px": res.corner_displacement(B2_SIZE),
            "inliers": int(res.inliers.sum()),
            "true_inliers_kept": int(res.inliers[:n_in].sum()), "xi_d": res.xi_d}


def true_corner_displacement() -> float:
    para, div = b2_cameras()
    r_d = np.hypot(div.cx + 0.5, div.cy + 0.5)
    return float(abs(r_d / (1 + B2_XI * r_d * r_d) - r_d))


# --- B-1: [B] Table 1 ----------------------------------------------------------------------
TABLE1_SENSORS = ("P-H", "Hyper", "Parab", "Dist")


def _table1_camera(name: str, R, c):
    K = np.array([[1.1, 0.02, 0.05], [0.0, 0.95, -0.03], [0.0, 0.0, 1.0]])
    if name == "P-H":
        return Perspective(K=K, R=R, center=c)
    if name == "Hyper":
        return Unified(xi=0.6, Hc=K, R=R, center=c)
    if name == "Parab":
        return Para(r=1.1, x0=0.05, y0=-0.03, skew=0.02, aspect=0.95 / 1.1, R=R, center=c)
    return Division(K=K, xi_d=-0.25, R=R, center=c)


def table1_null_dims(n: int = 300, seed: int = 0, tol: float = 1e-9) -> dict:
    """{(sensor_y, sensor_x): dim null(Ψ)} with both views 6-lifted ([B] Table 1).

    Two sensors in a virtual volume, n random points in front of both, noise-free;
    Ψ rows ``kron(y~', x~')`` normalised to unit norm; dimension = number of singular
    values below ``tol·σ_max``.
    """
    rng = np.random.default_rng(seed)
    poses = [(rotation(0.05, -0.08, 0.1), np.array([0.0, 0.0, 0.0])),
             (rotation(-0.1, 0.12, -0.05), np.array([0.6, -0.3, 0.2]))]
    X = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(3, 7, n)])
    out = {}
    for a in TABLE1_SENSORS:
        for b in TABLE1_SENSORS:
            cy = _table1_camera(a, *poses[0])
            cx = _table1_camera(b, *poses[1])
            ly = lift(cy.project(X), "veronese6")
            lx = lift(cx.project(X), "veronese6")
            s = np.linalg.svd(design_matrix(ly, lx), compute_uv=False)
            out[(a, b)] = int(np.sum(s < tol * s[0]))
    return out
