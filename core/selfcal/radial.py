"""Self-calibration of a radially symmetric camera from views of an unknown plane.

Reference: docs/algorithms.md §9.

Synopsis::

    pairs = [ViewPair(p0, p1), ViewPair(p0b, p2)]           # matches (N, 2) px, image i ↔ j
    fit = calibrate_at(pairs, centre=(511.5, 383.5), opts=RadialOptions(kind="central"))
    fit.profile.radii_px, fit.profile.r, fit.profile.d         # the cones, circle by circle
    res = self_calibrate_radial(pairs, (1024, 768), RadialOptions())   # radial_centre
    model = profile_model(res.fit.profile, res.fit.centre, (1024, 768), focal_px=300)

Pipeline at one candidate distortion centre (:func:`calibrate_at`): every pair is used in
both directions (each image once as the reference, whose distortion circles carry the
linear systems); per circle, Σ by RANSAC over 5-match samples
(:mod:`.radial_circles`); the common scale on (b23, b13); K = [K_pair1→2 K_pair2→1 …]
over the circles every direction has; its singular values decide the rank; central: the
rank-1 model fitted on the circles' inlier matches (:mod:`.radial_central`; per-circle Σ
on short arcs are ill-conditioned), started from the ray angles of
:func:`~.radial_factor.central_factor` (bounded at and beyond 90°, one gauge) and from
equidistant profiles; non-central: the refinement of :mod:`.radial_factor`. The distortion centre search is :mod:`.radial_centre`.

Units: pixels px; cones (r, d) in the thesis frame of each camera (see
:mod:`.radial_geometry`); central profiles as ray angles θ ∈ [0, π) (every direction on
the sphere, :func:`~.radial_factor.central_factor`) up to the central gauge.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import SelfCalibrationError
from .radial_circles import CircleFit, CircleOptions, Polar, bin_circles, check_tails, circle_residuals, \
    polar, solve_circle, stack_circles
from .radial_factor import Block, central_factor, central_radii, check_rank, left_basis, refine_noncentral
from .radial_pose import fit_homography, motions_from_homography, oriented_homography, ray_directions, \
    sphere_transfer, unit_rays
from .radial_central import central_fit, direction_rows, equidistant_starts
from .radial_profile import Profile, gauge
from .radial_refine import RefinedCentral

KIND_CHOICES = ("central", "noncentral")
SCORE_CHOICES = ("auto", "transfer", "azimuth")


def _clean_matches(a, b) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    if a.ndim != 2 or a.shape[1:] != (2,) or a.shape != b.shape:
        raise SelfCalibrationError(f"a view pair needs two (N, 2) arrays of matches, got "
                                   f"{np.shape(a)} and {np.shape(b)}")
    ok = np.isfinite(a).all(axis=1) & np.isfinite(b).all(axis=1)
    return a[ok], b[ok]


@dataclass(frozen=True)
class ViewPair:
    """Matches between two views of the plane: ``first[k]`` ↔ ``second[k]``, (N, 2) px.

    Both directions are used: the first view as the reference (its distortion circles
    carry the systems), then the second. Dense matching computes one field per
    direction (every pixel of one image matched into the other); pass the second
    direction's matches as ``back_first`` ↔ ``back_second`` (points of the second view
    on its own pixel grid); without them, the same matches serve both directions.
    """

    first: np.ndarray
    second: np.ndarray
    back_first: np.ndarray | None = None
    back_second: np.ndarray | None = None

    def __post_init__(self):
        a, b = _clean_matches(self.first, self.second)
        object.__setattr__(self, "first", a)
        object.__setattr__(self, "second", b)
        if (self.back_first is None) != (self.back_second is None):
            raise SelfCalibrationError("back_first and back_second go together")
        if self.back_first is None:
            object.__setattr__(self, "back_first", a)
            object.__setattr__(self, "back_second", b)
        else:
            a, b = _clean_matches(self.back_first, self.back_second)
            object.__setattr__(self, "back_first", a)
            object.__setattr__(self, "back_second", b)

    def directions(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """((reference, other) with the first view as reference, the same for the second)."""
        return (self.first, self.second), (self.back_second, self.back_first)


@dataclass(frozen=True)
class RadialOptions:
    """kind: ``central`` or ``noncentral``; ring_width: px, width of a distortion circle
    (a ring of the reference radius); min_matches: matches a circle needs (≥ 5); aspect:
    known pixel aspect ratio γ (v offsets are divided by it); rank_tol, rank_gap: K has
    rank 2 when s2/s1 > rank_tol and s2 > rank_gap · s3; circles: the per-circle RANSAC
    options; refine: central, refine the centre and the profile on every match after the
    factorisation (:mod:`.radial_refine`; done by :func:`~.radial_centre.self_calibrate_radial`).
    On by default, the best result the pipeline has: on the real chessboard sets it is
    far better than the factorisation alone (benchmarks/selfcal_radial.py), and on two
    rendered views matched densely by DIS too (ray angles within 0.02° RMS against the
    factorisation's 0.14°, at the searched centre); with the transfer search it costs
    nothing more (the search ends in it);
    centre_score: the centre search's score, ``transfer`` (central: the whole model's
    transfer error, :mod:`.radial_centre`), ``azimuth`` (eq. 10.2, the thesis's; biased
    on partial views) or ``auto`` (the default: ``transfer`` for the central model,
    ``azimuth`` for the non-central one, which the transfer score does not model)."""

    kind: str = "central"
    ring_width: float = 2.0
    min_matches: int = 8
    aspect: float = 1.0
    rank_tol: float = 1e-6
    rank_gap: float = 10.0
    circles: CircleOptions = field(default_factory=CircleOptions)
    refine: bool = True
    centre_score: str = "auto"

    @property
    def search_score(self) -> str:
        """The centre search's score, ``auto`` resolved: ``transfer`` or ``azimuth``."""
        if self.centre_score != "auto":
            return self.centre_score
        return "transfer" if self.kind == "central" else "azimuth"

    def __post_init__(self):
        if self.kind not in KIND_CHOICES:
            raise SelfCalibrationError(f"kind must be one of {', '.join(KIND_CHOICES)}, got {self.kind!r}")
        if self.centre_score not in SCORE_CHOICES:
            raise SelfCalibrationError(f"centre_score must be one of {', '.join(SCORE_CHOICES)}, "
                                       f"got {self.centre_score!r}")
        if self.min_matches < 5:
            raise SelfCalibrationError(f"a circle needs at least 5 matches, got min_matches={self.min_matches}")
        if not (self.ring_width > 0 and self.aspect > 0):
            raise SelfCalibrationError("ring_width and aspect must be positive")


@dataclass(frozen=True)
class DirectedCircles:
    """One direction of a pair: which view is the reference, the matches' polar
    coordinates, and per used circle (ring index → indices into the matches, fit)."""

    pair: int
    reverse: bool
    pol: Polar
    rings: dict[int, np.ndarray]
    fits: dict[int, CircleFit]


@dataclass(frozen=True)
class RadialFit:
    """The calibration at one centre.

    centre (2,) px; profile: the cones; K (n, 4 × directions); singular_values of K;
    directions: per direction its circles; score: px, the centre-search score (truncated
    RMS of the azimuth residuals, eq. 10.2, of the rank-constrained K); rms_px: RMS
    azimuth residual of the inliers; transfer_px: central, the truncated RMS transfer
    error of the plane homography between the profile's rays (eq. 10.2 and the second
    minor eq. 10.4 together; NaN when non-central) — a diagnostic, not in the score:
    its interpolation error between circles dominates it near the optimum; warnings;
    refinement: the joint refinement (:class:`~.radial_refine.RefinedCentral`) whose
    centre and profile this fit carries, or None (K, singular_values, directions, score
    and rms_px are the factorisation's, at the centre the search chose).
    """

    centre: np.ndarray
    profile: Profile
    K: np.ndarray
    singular_values: np.ndarray
    directions: tuple[DirectedCircles, ...]
    score: float
    rms_px: float
    transfer_px: float
    warnings: tuple[str, ...] = ()
    refinement: "RefinedCentral | None" = None


def _directed(pairs: list[ViewPair], centre, opts: RadialOptions) -> tuple[list[DirectedCircles], list[int]]:
    """Every direction's circles; only the rings with ``min_matches`` in every direction
    are solved (the others cannot enter K). Also returns the per-direction count of rings
    with enough matches (for the refusal's reason)."""
    binned = []
    for k, pr in enumerate(pairs):
        for reverse, (ref, oth) in zip((False, True), pr.directions()):
            pol = polar(ref, oth, centre, opts.aspect)
            groups = bin_circles(pol.r_ref, opts.ring_width, opts.min_matches)
            binned.append((k, reverse, pol, {int(np.floor(pol.r_ref[g[0]] / opts.ring_width)): g for g in groups}))
    keep = set.intersection(*(set(b[3]) for b in binned))
    out = []
    for k, reverse, pol, groups in binned:
        rings, fits = {}, {}
        for ring in sorted(keep):
            g = groups[ring]
            fit = solve_circle(pol.alpha[g], pol.beta[g], pol.r_other[g], opts.circles)
            if fit.inliers.sum() >= 5:
                rings[ring], fits[ring] = g, fit
        out.append(DirectedCircles(k, reverse, pol, rings, fits))
    return out, [len(b[3]) for b in binned]


def _truncated_rms(e: np.ndarray, cap: float) -> float:
    """√mean(min(e, cap)²) over the finite errors (px); ``cap`` when there are none."""
    e = np.asarray(e, float)
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(np.minimum(e, cap) ** 2))) if len(e) else cap


def calibrate_at(pairs: list[ViewPair], centre, opts: RadialOptions = RadialOptions(),
                 resolve: bool = True) -> RadialFit:
    """Self-calibrate with the distortion centre fixed at ``centre`` (u, v) px.

    resolve: False skips the non-central refinement (the score needs only K); the
    profile is then the central one.

    Raises SelfCalibrationError on degenerate input, with the reason: no view pair, too
    few circles with ≥ ``min_matches`` matches, a degenerate motion (b13 = b23 = 0, or K of
    rank 1 for the non-central model).
    """
    if not pairs:
        raise SelfCalibrationError("radially symmetric self-calibration needs at least one view pair")
    centre = np.asarray(centre, float).reshape(2)
    dirs, counts = _directed(pairs, centre, opts)
    common = sorted(set.intersection(*(set(d.rings) for d in dirs)))
    need = 3 if opts.kind == "central" else 6
    if len(common) < need:
        raise SelfCalibrationError(
            f"only {len(common)} distortion circles have at least {opts.min_matches} matches in every "
            f"direction of every view pair (per direction: {counts}); need {need} — add matches, "
            "widen ring_width or lower min_matches")
    sigmas = [np.array([d.fits[r].sigma for r in common]) for d in dirs]
    radii_px = np.array([np.mean(np.concatenate([d.pol.r_ref[d.rings[r]] for d in dirs])) for r in common])
    if opts.kind == "central":
        for sg in sigmas:
            check_tails(sg)
        cf = central_factor(sigmas)
        rows = [direction_rows(*_block_matches(d, common)[:2]) for d in dirs]
        mf = central_fit(rows, len(common), [("per-circle factorisation", cf.theta)] + equidistant_starts(radii_px),
                         3.0 * opts.circles.threshold_px)
        theta = gauge(mf.theta, 1.0 / np.median(np.abs(np.tan(mf.theta))))
        K, sig_hat, profile = cf.K, mf.sigma_hat, Profile.from_angles(radii_px, theta)
    else:
        K, sig_hat, rc = _tail_factor(sigmas)
        profile = Profile.central(radii_px, rc)
    s = np.linalg.svd(K, compute_uv=False)
    warnings = []
    w = check_rank(s, opts.kind, opts.rank_tol, opts.rank_gap)
    if w:
        warnings.append(w)
    az = np.concatenate([circle_residuals(sig_hat[j][i], d.pol.alpha[d.rings[ring]], d.pol.beta[d.rings[ring]],
                                          d.pol.r_other[d.rings[ring]])
                         for j, d in enumerate(dirs) for i, ring in enumerate(common)])
    cap = 3.0 * opts.circles.threshold_px
    inl = az <= opts.circles.threshold_px
    rms = float(np.sqrt(np.mean(az[inl] ** 2))) if inl.any() else float("nan")
    score = _truncated_rms(az, cap)
    transfer = float("nan")
    if opts.kind == "central":
        transfer = _truncated_rms(_central_transfer(dirs, common, profile), cap)
    elif resolve:
        profile = _noncentral(dirs, common, radii_px, K, rc, len(pairs))
    return RadialFit(centre, profile, K, s, tuple(dirs), float(score), rms, transfer, tuple(warnings))


def _tail_factor(sigmas: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The thesis's resolution (non-central): every circle's Σ scaled to the common
    (b23, b13) (§9.3 step 2), K (n, 4 J), every Σ rebuilt from the rank-2 K (J, n, 6), and
    the central radii r (n,) (K's first left singular vector; tan θ, the start of the
    non-central refinement)."""
    blocks, tails = [], []
    for sg in sigmas:
        Kb, b, _ = stack_circles(list(sg))
        blocks.append(Kb)
        tails.append(b)
    K = np.hstack(blocks)
    u, sv, vt = np.linalg.svd(K, full_matrices=False)
    K_hat = (u[:, :2] * sv[:2]) @ vt[:2]
    n = len(K)
    sig_hat = np.array([np.hstack([K_hat[:, 4 * j:4 * j + 4], np.tile(b, (n, 1))]) for j, b in enumerate(tails)])
    return K, sig_hat, central_radii(K)


def _block_matches(d: DirectedCircles, common: list[int]) -> tuple[Polar, np.ndarray, np.ndarray]:
    """The inlier matches of a direction on the common circles: polar, circle labels, indices."""
    idx, lab = [], []
    for i, ring in enumerate(common):
        g = d.rings[ring][d.fits[ring].inliers]
        idx.append(g)
        lab.append(np.full(len(g), i))
    idx = np.concatenate(idx)
    p = d.pol
    return Polar(p.r_ref[idx], p.beta[idx], p.r_other[idx], p.alpha[idx]), np.concatenate(lab), idx


def _central_transfer(dirs: list[DirectedCircles], common: list[int], profile: Profile) -> np.ndarray:
    """Transfer errors (px, first order) of every inlier match, per direction, through the
    plane homography of the central profile's rays on the sphere (docs/algorithms.md §9.4's
    second minor with eq. 10.2)."""
    out = []
    for d in dirs:
        pol, _, _ = _block_matches(d, common)
        th_ref, th_oth = profile.theta_of(pol.r_ref), profile.theta_of(pol.r_other)
        ok = np.isfinite(th_ref) & np.isfinite(th_oth)
        if ok.sum() < 8:
            continue
        e_ref = unit_rays(th_ref[ok], pol.beta[ok])
        H = oriented_homography(e_ref, unit_rays(th_oth[ok], pol.alpha[ok]))
        rad, tan = sphere_transfer(e_ref @ H.T, th_oth[ok], pol.alpha[ok], pol.r_other[ok],
                                   profile.dtheta_of(pol.r_other[ok]))
        out.append(np.nan_to_num(np.hypot(rad, tan), nan=1e9))          # pointing away: truncated
    return np.concatenate(out) if out else np.zeros(0)


def _subsample(block: Block, m: int, seed: int = 0) -> Block:
    """At most ``m`` matches of a block (for the multi-start of the refinement)."""
    if len(block.label) <= m:
        return block
    idx = np.sort(np.random.default_rng(seed).choice(len(block.label), m, replace=False))
    p = block.pol
    pol = Polar(p.r_ref[idx], p.beta[idx], p.r_other[idx], p.alpha[idx])
    return Block(block.pair, block.reverse, pol, block.label[idx])


def _in_front(plane: np.ndarray, e_ref: np.ndarray) -> bool:
    """Most central rays (0, 0, 1) + λ e, λ > 0, meet the plane (A, B, C) · X = 1."""
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (1.0 - plane[2]) / (e_ref @ plane)
    return bool(np.mean(lam > 0) > 0.5)


FOCAL_STARTS = tuple(s * 3.0 ** k for k in range(0, 5) for s in (1.0, -1.0))


def _noncentral(dirs, common, radii_px, K, rc, n_pairs) -> Profile:
    """Non-central cones: starts from the central solution at several slope scales
    ("focal lengths", :data:`FOCAL_STARTS`; central data cannot fix it, non-central data
    can, weakly) and homography decompositions, each refined briefly on a subsample;
    the best is refined on every match (:func:`~.radial_factor.refine_noncentral`)."""
    blocks = []
    for d in dirs:
        pol, lab, _ = _block_matches(d, common)
        blocks.append(Block(d.pair, d.reverse, pol, lab))
    small = [_subsample(b, 200) for b in blocks]
    U2 = left_basis(K)
    c = 1.0 / np.abs(U2[:, 0]).max()
    best = None
    for f in FOCAL_STARTS:
        central = Profile.central(radii_px, rc * f)
        starts = []
        for k in range(n_pairs):
            fwd = next(b for b in blocks if b.pair == k and not b.reverse)
            e_ref = ray_directions(central.r_of(fwd.pol.r_ref), fwd.pol.beta)
            e_oth = ray_directions(central.r_of(fwd.pol.r_other), fwd.pol.alpha)
            ok = np.isfinite(e_oth).all(axis=1) & np.isfinite(e_ref).all(axis=1)
            if ok.sum() < 8:
                raise SelfCalibrationError(f"view pair {k}: too few matches inside the calibrated radii")
            cands = motions_from_homography(fit_homography(e_ref[ok], e_oth[ok]), 10.0)
            starts.append([m for m in cands if _in_front(m[2], e_ref[ok])] or cands)
        for j in range(max(len(s) for s in starts)):
            motions = [s[j % len(s)] for s in starts]
            X0 = np.array([[f * c, c], [0.01 * f * c, 0.0]])
            rho, dd, mo, rms = refine_noncentral(small, U2, motions, X0, max_nfev=60)
            if np.isfinite(rms) and (best is None or rms < best[0]):
                best = (rms, mo, rho, dd)
    if best is None:
        raise SelfCalibrationError("the non-central refinement found no start")
    _, mo, rho, dd = best
    X = np.linalg.lstsq(U2, np.column_stack([rho, rho * dd]), rcond=None)[0]
    rho, dd, _, _ = refine_noncentral(blocks, U2, mo, X, max_nfev=400)
    return Profile.noncentral(radii_px, rho, dd)
