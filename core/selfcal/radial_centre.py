"""The distortion-centre search and the whole self-calibration (docs/algorithms.md §9.4).

Synopsis::

    res = self_calibrate_radial(pairs, (1024, 768), RadialOptions(kind="central"))
    res.fit.centre, res.fit.profile            # the calibration at the chosen centre
    res.search.centres, res.search.scores      # every candidate scored: a heat map
    initial_centre((1024, 768))                # image centre; or a mirror-boundary conic's

Search (docs/algorithms.md §9.4): start at the image centre (fisheye, pinhole) or at the
centre of the mirror-boundary conic (catadioptric: :func:`boundary_centre`); score a
square grid of candidates, move to the best one (re-centring the grid while the best
lies on its border). Two scores (``RadialOptions.centre_score``; ``auto``, the default,
is ``transfer`` for the central model and ``azimuth`` for the non-central one):

* ``transfer`` (central only): :func:`transfer_score`, the profile likelihood of the
  centre under the whole central model — a smooth profile and one plane homography per
  view pair fitted with the centre held at the candidate, scored by the transfer error
  (radial and tangential) of the same matches (a subsample of at most
  :data:`SCORE_MATCHES` per pair and direction) at every candidate. Only the coarsest
  step is gridded, from the centre out, each candidate's fit warm-started from the
  nearest scored one's; the joint refinement with the centre free (:mod:`.radial_refine`,
  the centre one of its parameters, on all matches) then finds the minimum from the
  grid's best; the grid's scores, with the design effect of the residuals
  (:mod:`.radial_covariance`), give the centre's standard error (:func:`centre_covariance`).
* ``azimuth``, the thesis's: :attr:`RadialFit.score` (eq. 10.2 of the rank-1 model
  fitted at the candidate), refined level by level (``steps``, px). Biased on partial
  views (docs/algorithms.md §9.4): the per-ring cones are free, so a misplaced centre's
  radial errors are absorbed by the ring angles and only second-order azimuth errors
  remain, while the matches it averages (those on rings every direction shares) change
  with the candidate.

A candidate where the calibration fails scores +inf. The non-central model is searched
with the azimuth score and resolved once, at the chosen centre; the central model may
then be refined on every match (:func:`refined`); a centre given by the user is held.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from ..jobs import Reporter
from .errors import SelfCalibrationError
from .radial import RadialFit, RadialOptions, ViewPair, calibrate_at
from .radial_covariance import design_effect
from .radial_refine import RefinedCentral, refine_central


@dataclass(frozen=True)
class CentreSearch:
    """Every scored candidate: centres (M, 2) px, scores (M,) px (inf: failed), level
    (M,) the grid level (0 = coarsest); ``converged``: the best centre is not on the
    border of the finest grid (transfer score: of the coarse grid, and the refinement
    ended inside it); refinement: the transfer score's free-centre refinement (its
    centre and score are the last candidate, one level above the grid's), else None;
    centre_cov: (2, 2) px², the centre's covariance (:func:`centre_covariance`), None
    for the azimuth score or where the grid's scores are not convex."""

    centres: np.ndarray
    scores: np.ndarray
    level: np.ndarray
    converged: bool
    refinement: RefinedCentral | None = None
    centre_cov: np.ndarray | None = None

    @property
    def centre_sigma(self) -> np.ndarray | None:
        """(σ_u, σ_v) px: the centre's standard errors (transfer score), or None."""
        return None if self.centre_cov is None else np.sqrt(np.diag(self.centre_cov))


@dataclass(frozen=True)
class RadialResult:
    """fit: the calibration at the chosen centre; search: the centre search (None when
    the centre was given); warnings: fit's and the search's (§10.4 item 13)."""

    fit: RadialFit
    search: CentreSearch | None
    warnings: tuple[str, ...]

    @property
    def centre_sigma(self) -> np.ndarray | None:
        """(σ_u, σ_v) px, the searched centre's standard errors (the transfer search's
        refinement), or None (azimuth search, or the centre given)."""
        return None if self.search is None else self.search.centre_sigma


def initial_centre(image_size) -> np.ndarray:
    """The image centre ((w - 1) / 2, (h - 1) / 2) px."""
    w, h = image_size
    return np.array([(w - 1) / 2.0, (h - 1) / 2.0])


def boundary_centre(image: np.ndarray, threshold: int = 10) -> np.ndarray:
    """Centre (2,) px of the ellipse fitted to the boundary of the bright image area of a
    catadioptric (or fisheye) image: the image of the mirror rim. image: (H, W) uint8."""
    mask = (np.asarray(image) > threshold).astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise SelfCalibrationError("no bright area: the mirror boundary cannot be found")
    c = max(contours, key=len)
    if len(c) < 5:
        raise SelfCalibrationError("the mirror boundary has too few points for a conic")
    (u, v), _, _ = cv2.fitEllipse(c)
    return np.array([u, v], float)


def _score(pairs, centre, opts) -> float:
    """The azimuth score of one candidate centre; +inf where the calibration is refused."""
    try:
        return calibrate_at(pairs, centre, opts, resolve=False).score
    except SelfCalibrationError:
        return float("inf")


def _points(pairs: list[ViewPair]) -> np.ndarray:
    return np.vstack([x for p in pairs for x in (p.first, p.second, p.back_first, p.back_second)])


def _reach(pairs: list[ViewPair], centre) -> float:
    """px: just beyond the farthest match from ``centre`` (the profile's outermost knot,
    so that every match enters the fit)."""
    return float(np.linalg.norm(_points(pairs) - np.asarray(centre, float), axis=1).max()) * (1 + 1e-6) + 1e-6


#: Evaluations of a candidate's transfer-score fit (warm-started from its neighbour's) and
#: of the free refinement that ends the search.
SCORE_NFEV = 40
REFINE_NFEV = 200
#: Matches per pair and direction of a candidate's score (the refinement uses all, up to
#: :data:`~.radial_refine.MAX_MATCHES`): the grid only has to bracket the minimum.
SCORE_MATCHES = 300


def transfer_score(pairs: list[ViewPair], centre, aspect: float = 1.0) -> float:
    """The transfer score of a candidate centre (u, v) px: the truncated RMS transfer
    error (px, each match capped at 3 px) of the joint central model refined with the
    centre held there (:func:`~.radial_refine.refine_central` from its equidistant
    starts, no factorisation), on every match of ``pairs`` (the profile reaches the
    farthest one, so that all candidates are scored on the same matches); +inf where
    the refinement is refused."""
    fit = _transfer_fit(pairs, centre, aspect, None, 4 * SCORE_NFEV)
    return float("inf") if fit is None else fit.truncated_px


def _transfer_fit(pairs, centre, aspect, warm: RefinedCentral | None, nfev: int) -> RefinedCentral | None:
    """The centre-held fit of a candidate (from ``warm``, else from the multi-start), or
    None where it is refused."""
    try:
        return refine_central(pairs, None, centre, aspect=aspect, fix_centre=True,
                              radius_px=_reach(pairs, centre), max_nfev=nfev, warm=warm,
                              max_matches=SCORE_MATCHES)
    except SelfCalibrationError:
        return None


class _TransferScore:
    """The transfer score as the search calls it: each candidate's fit is warm-started
    from the fit of the nearest candidate already scored (the profile and homographies
    change little over a grid step; a cold multi-start per candidate cost 5–10× more),
    the first one from the multi-start; ``fits`` keeps every candidate's fit."""

    def __init__(self, pairs, aspect: float):
        self.pairs, self.aspect, self.fits = pairs, aspect, {}

    def nearest(self, centre) -> RefinedCentral | None:
        if not self.fits:
            return None
        c = np.asarray(centre, float)
        return min(self.fits.values(), key=lambda f: float(np.linalg.norm(f.centre - c)))

    def __call__(self, centre) -> float:
        warm = self.nearest(centre)
        fit = _transfer_fit(self.pairs, centre, self.aspect, warm, SCORE_NFEV if warm else 4 * SCORE_NFEV)
        if fit is None:
            return float("inf")
        self.fits[(round(centre[0], 6), round(centre[1], 6))] = fit
        return fit.truncated_px


def profile_covariance(centres: np.ndarray, scores: np.ndarray, n_matches: int) -> np.ndarray | None:
    """(2, 2) px²: the centre's covariance from the transfer scores (M,) px of the
    candidates (M, 2) px within two grid steps of the best (a 5 × 5 block), each the
    truncated RMS transfer error of ``n_matches`` matches with the centre held there.

    The profile likelihood of the centre were the residuals independent: with
    σ̂² = s_min² / 2 per residual component (radial, tangential), χ²(c) = 2 N s(c)² / s_min²; a quadratic fitted to it,
    χ² ≈ χ²_min + (c - ĉ)ᵀ A (c - ĉ), gives the covariance A⁻¹ (Δχ² = 1 at 1 σ). Why not
    the free refinement's Hessian (or its sandwich): with noisy matches the cost is
    rugged at the pixel scale (the refinement ends in one of several local minima ≈ 1 px
    apart, each steeper than the likelihood's envelope); on simulated boards that
    curvature gave standard errors ≈ 2× too small (the true centre outside 2σ in most
    runs), the envelope over the grid does not. None when A is not positive definite
    (the score does not rise away from the best) or fewer than 6 candidates score."""
    c, s = np.asarray(centres, float), np.asarray(scores, float)
    ok = np.isfinite(s)
    if ok.sum() < 6:
        return None
    k = int(np.argmin(np.where(ok, s, np.inf)))
    steps = np.diff(np.unique(np.round(c[ok, 0], 6)))
    step = float(steps.min()) if len(steps) else 0.0
    near = ok & (np.abs(c - c[k]).max(axis=1) <= 2 * step + 1e-6)
    if near.sum() < 6 or not s[k] > 0:
        return None
    d = c[near] - c[k]
    chi2 = 2.0 * n_matches * (s[near] / s[k]) ** 2
    X = np.column_stack([np.ones(len(d)), d, d[:, 0] ** 2, 2 * d[:, 0] * d[:, 1], d[:, 1] ** 2])
    p = np.linalg.lstsq(X, chi2, rcond=None)[0]
    A = np.array([[p[3], p[4]], [p[4], p[5]]])
    return np.linalg.inv(A) if np.all(np.linalg.eigvalsh(A) > 0) else None


def centre_covariance(ref: RefinedCentral, centres: np.ndarray, scores: np.ndarray,
                      aspect: float = 1.0) -> np.ndarray | None:
    """(2, 2) px²: the searched centre's covariance, the grid's profile likelihood
    (:func:`profile_covariance`, on the refinement's ``n_matches``: the envelope over the
    grid follows the score's non-quadratic shape) times the design effect of its
    correlated, unequally noisy residuals (:func:`~.radial_covariance.design_effect`:
    N / κ effective independent observations). None when either is undefined."""
    grid = profile_covariance(centres, scores, ref.n_matches)
    k = None if grid is None else design_effect(ref, aspect)
    return None if k is None else k * grid


#: Moves of a level's grid onto a best candidate on its border, at most (see search_centre).
MAX_MOVES = 6


def _level(score, centre, step: float, half_width: int, seen: dict, rep: Reporter, label: str):
    """Score the (2 half_width + 1)² grid spaced ``step`` about ``centre``; returns its
    centres (M, 2), scores (M,) and whether the best lies on the grid's border."""
    offs = np.arange(-half_width, half_width + 1) * step
    grid = [(du, dv) for dv in offs for du in offs]
    cs, sc = [], []
    for du, dv in sorted(grid, key=lambda o: np.hypot(*o)):      # from the centre out (warm starts)
        rep.check()
        c = centre + (du, dv)
        key = (round(c[0], 6), round(c[1], 6))
        if key not in seen:
            seen[key] = score(c)
            rep.step(label)
        cs.append(c)
        sc.append(seen[key])
    cs, sc = np.array(cs), np.array(sc)
    k = int(np.argmin(sc))
    return cs, sc, bool(np.any(np.abs(cs[k] - centre) > (half_width - 0.5) * step))


def search_centre(pairs: list[ViewPair], start, opts: RadialOptions = RadialOptions(),
                  steps=(16.0, 4.0, 1.0), half_width: int = 2, progress=None, cancel=None,
                  matches: list[ViewPair] | None = None) -> CentreSearch:
    """Coarse-to-fine grid search of the distortion centre around ``start`` (u, v) px.

    Each level scores (2 half_width + 1)² candidates spaced ``step`` px about the current
    best, then moves to the best; levels use ``steps`` in order. A best candidate on the
    border of its grid does not bracket the minimum (the score is still falling towards
    the outside), so the level's grid is re-centred on it and scored again (candidates
    already scored are reused), at most :data:`MAX_MOVES` times per level; ``converged``
    is False when the finest level's best is still on its border after that.
    ``opts.search_score`` ``transfer``: only ``steps[0]`` is gridded, scored by
    :func:`transfer_score` on ``matches`` (default ``pairs``: any matches, they need no
    circles), then the free-centre refinement from the best candidate (see the module
    docstring; ``centre_sigma``: the centre's standard error). progress(done, total,
    message) and cancel (an Event-like with
    ``is_set``) as in core.jobs; the total counts the grids without moves.
    """
    transfer = opts.search_score == "transfer"
    if transfer and opts.kind != "central":
        raise SelfCalibrationError("the transfer score of the centre search is for the central model; "
                                   "use centre_score='azimuth'")
    matches = pairs if matches is None else matches
    levels_steps = tuple(steps[:1]) if transfer else tuple(steps)
    rep = Reporter(progress, cancel, total=len(levels_steps) * (2 * half_width + 1) ** 2 + transfer)
    score = _TransferScore(matches, opts.aspect) if transfer else (lambda c: _score(pairs, c, opts))
    best = np.asarray(start, float)
    centres, scores, levels = [], [], []
    seen: dict[tuple[float, float], float] = {}
    border = True
    for lev, step in enumerate(levels_steps):
        for move in range(MAX_MOVES + 1):
            cs, sc, border = _level(score, best, step, half_width, seen, rep,
                                    f"distortion centre: level {lev + 1}/{len(levels_steps)}")
            centres.append(cs)
            scores.append(sc)
            levels.append(np.full(len(sc), lev))
            if not np.isfinite(sc.min()):
                why = "a view pair has too few matches" if transfer else "too few matches per circle anywhere"
                raise SelfCalibrationError(f"no candidate distortion centre gives a calibration: {why}")
            best = cs[int(np.argmin(sc))]
            if not border:
                break
    if not transfer:
        return CentreSearch(np.vstack(centres), np.concatenate(scores), np.concatenate(levels), not border)
    ref = refine_central(matches, None, best, aspect=opts.aspect, radius_px=_reach(matches, best),
                         max_nfev=REFINE_NFEV, warm=score.nearest(best))
    rep.step("distortion centre: refinement")
    inside = bool(np.all(np.abs(ref.centre - best) <= half_width * levels_steps[0]))
    cov = centre_covariance(ref, np.vstack(centres), np.concatenate(scores), opts.aspect)
    return CentreSearch(np.vstack(centres + [ref.centre[None]]), np.concatenate(scores + [[ref.truncated_px]]),
                        np.concatenate(levels + [[1]]), not border and inside, ref, cov)


def refined(pairs: list[ViewPair], fit: RadialFit, opts: RadialOptions, fix_centre: bool = False) -> RadialFit:
    """``fit`` with the centre (unless ``fix_centre``) and the profile of the joint
    refinement (:func:`~.radial_refine.refine_central`) on every match of ``pairs``,
    when ``opts`` asks for it and the model is central. The profile reaches the 99th
    percentile of the matches' distances from the centre (where the matches are, not
    only the factorisation's circles); transfer_px becomes the refinement's RMS
    transfer error."""
    if opts.kind != "central" or not opts.refine:
        return fit
    common = sorted(set.intersection(*(set(d.rings) for d in fit.directions)))
    counts = [sum(len(d.rings[r]) for d in fit.directions) for r in common]
    pts = np.vstack([x for p in pairs for x in (p.first, p.second, p.back_first, p.back_second)])
    reach = float(np.percentile(np.linalg.norm(pts - fit.centre, axis=1), 99))
    ref = refine_central(pairs, fit.profile, fit.centre, counts, opts.aspect, fix_centre, reach)
    return replace(fit, centre=ref.centre, profile=ref.profile, transfer_px=ref.rms_px, refinement=ref)


def self_calibrate_radial(pairs: list[ViewPair], image_size, opts: RadialOptions = RadialOptions(),
                          centre=None, start=None, steps=(16.0, 4.0, 1.0), progress=None,
                          cancel=None, matches: list[ViewPair] | None = None) -> RadialResult:
    """Self-calibrate: search the distortion centre (unless ``centre`` is given) from
    ``start`` (default: the image centre), then calibrate there (the factorisation on
    ``pairs``).

    matches: the matches of the transfer score and of the refinement (default
    ``pairs``); they need no circles, so measured sparse matches (e.g. chessboard
    corners matched by id) can serve where ``pairs`` are densified from them — the
    interpolant's error is systematic and biases the centre. With the transfer score
    and ``opts.refine``, the fit carries the search's free-centre refinement.

    Raises SelfCalibrationError on degenerate input (see :func:`calibrate_at`).
    """
    matches = pairs if matches is None else matches
    if centre is not None:
        fit = refined(matches, calibrate_at(pairs, centre, opts), opts, fix_centre=True)
        return RadialResult(fit, None, fit.warnings)
    start = initial_centre(image_size) if start is None else np.asarray(start, float)
    search = search_centre(pairs, start, opts, steps, progress=progress, cancel=cancel, matches=matches)
    if search.refinement is not None:
        ref = search.refinement
        fit = calibrate_at(pairs, ref.centre, opts)
        if opts.refine:
            fit = replace(fit, profile=ref.profile, transfer_px=ref.rms_px, refinement=ref)
    else:
        k = int(np.argmin(np.where(search.level == search.level.max(), search.scores, np.inf)))
        fit = refined(matches, calibrate_at(pairs, search.centres[k], opts), opts)
    warnings = list(fit.warnings)
    if not search.converged:
        warnings.append("the distortion-centre search did not converge (best centre on the "
                        "border of the finest grid)")
    return RadialResult(fit, search, tuple(warnings))
