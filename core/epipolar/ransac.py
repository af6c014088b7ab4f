"""Robust estimation: LO-RANSAC around the linear lifted-F estimator.

References: docs/epipolar.md §2.3, §5 step 5.

The error of a correspondence is the combined distance to its epipolar curves in
pixels (:func:`core.epipolar.curves.epipolar_residuals`); hypotheses are scored by the
truncated quadratic (MSAC) cost. Hypotheses are the unconstrained linear solutions of
minimal samples in one global normalisation (rank truncation of a noisy 4×4 / 6×6 would
spoil them); each new best starts a local optimisation (:func:`local_optimisation`:
linear fits of non-minimal samples of its consensus, refitted on their own); the iteration count adapts to the inlier ratio; the result is the full estimate on the informative inliers (:func:`informative`).

Pairs with 35-point linear samples (6-lifted para6 / division6 views, and the rank-3
persp · hyperbolic pairs) are searched through a 4-lift proxy pair with small samples,
then refitted with their own estimator on the proxy consensus and re-scored with the
true curve distances (:func:`ransac_fundamental`).

Synopsis::

    res = ransac_fundamental(px1, px2, "para", "persp", threshold=1.5, seed=0)
    res.fundamental, res.inliers, res.residuals, res.iterations
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.jobs import Reporter

from .curves import epipolar_residuals
from .errors import Degenerate, EpipolarError, TooFewCorrespondences
from .estimate import (_AFFINE_ENTRIES, _FOUR_LIFT_PROXY, _check_pixels, _lift_jacobian,
                       design_matrix, estimate_fundamental, fit_hyperbolic,
                       normalising_transform)
from .fundamental import Fundamental, PairSpec, pair_spec
from .lifting import homogeneous, lift, lift_homogeneous, lift_transform

#: kinds searched through a proxy with small samples: 6-lifted views through their 4-lift
#: (exact for division views), hyperbolic views through a division-model 4-lift (the
#: unified model's deviation from a pinhole is close to a division-model distortion)
_PROXY = {**_FOUR_LIFT_PROXY, "hyper": "division"}


@dataclass(frozen=True)
class RansacResult:
    """fundamental: refit on all inliers; inliers (N,) bool; residuals (N,) px (combined
    epipolar distance under the final F); iterations run; converged: the requested
    confidence was reached before ``max_iterations``."""

    fundamental: Fundamental
    inliers: np.ndarray
    residuals: np.ndarray
    iterations: int
    threshold: float
    converged: bool


def _residuals(fund, p1, p2, lifted) -> np.ndarray:
    e = epipolar_residuals(fund, p1, p2, lifted)[2]
    return np.where(np.isfinite(e), e, np.inf)


def informative(fund, p1, p2, lifted, inliers, factor: float = 10.0) -> np.ndarray:
    """Inliers (N,) bool that constrain F, for refitting.

    For a consistent match the ratio of its two curve distances d1/d2 = |∇2 c|/|∇1 c|
    does not depend on the noise but only on where the match lies; it explodes next to
    an epipole, where every curve passes and the other image's curve is undefined. A
    wrong match there looks consistent and pins the epipole, so matches whose ratio is
    ``factor`` times off the inliers' median are left out of the fit (not of the inliers).
    """
    d1, d2, _ = epipolar_residuals(fund, p1, p2, lifted)
    with np.errstate(invalid="ignore", divide="ignore"):
        lr = np.log(d1 / d2)
    ok = inliers & np.isfinite(lr)
    if ok.sum() < 3:
        return inliers
    med = np.median(lr[ok])
    return ok & (np.abs(lr - med) <= np.log(factor)) | (inliers & (d1 == 0) & (d2 == 0))


def leverage_outliers(p1, p2, spec, inliers, threshold, lifted, max_checks: int = 25) -> np.ndarray:
    """(N,) bool: inliers that only fit because they steer the fit (leave-one-out test).

    A wrong match far out in a lifted image (large |q|² entries) has a high leverage on
    the linear fit, which then passes through it. For the inliers of highest leverage
    (above three times the mean of the normalised design's hat-matrix diagonal), F is
    refitted without the point; a point that is then farther than ``threshold`` from its
    epipolar curves is flagged.
    """
    out = np.zeros(len(p1), bool)
    idx = np.flatnonzero(inliers)
    T1, T2 = normalising_transform(p1[idx]), normalising_transform(p2[idx])
    L1, L2 = lift_transform(T1, spec.lift1), lift_transform(T2, spec.lift2)
    A = design_matrix(lifted[0][idx] @ L1.T, lifted[1][idx] @ L2.T)
    if spec.structure == "affine":
        A = A[:, _AFFINE_ENTRIES]
    m = A.shape[1]
    if len(idx) <= m + 1:
        return out
    U = np.linalg.svd(A, full_matrices=False)[0]
    h = (U[:, :m - 1] ** 2).sum(axis=1)
    cand = np.argsort(-h)[:max_checks]
    cand = cand[h[cand] > 3 * (m - 1) / len(idx)]
    for k in cand:
        keep = np.ones(len(idx), bool)
        keep[k] = False
        f = np.linalg.svd(A[keep], full_matrices=False)[2][-1]
        if spec.structure == "affine":
            full = np.zeros(9)
            full[_AFFINE_ENTRIES] = f
            f = full
        Fk = Fundamental(L1.T @ f.reshape(spec.shape) @ L2, spec)
        i = idx[k]
        e = _residuals(Fk, p1[i:i + 1], p2[i:i + 1], (lifted[0][i:i + 1], lifted[1][i:i + 1]))
        out[i] = e[0] >= threshold
    return out


def _fit_hyperbolic_robust(p1, p2, spec, use, threshold, lifted, factor: float = 10.0,
                           candidates: int = 2, max_drops: int = 2):
    """Structured persp · hyperbolic F on the matches ``use`` (N,) bool, without the wrong
    matches it bends to.

    With a few dozen matches in a narrow field of view, a direction of the 13 parameters
    can rest on one far-out match, and a wrong match there is fitted exactly (the linear
    leverage test, :func:`leverage_outliers`, sees nothing with 36 unknowns). So the
    matches of largest leave-one-out residual ``r / (1 − h)`` (h: hat-matrix diagonal of
    the structured fit) above ``factor`` × ``threshold`` px are left out in turn, and a
    refit is kept when it lowers the truncated quadratic (MSAC) cost of all N matches in
    the true curve distances: a correct match that alone fixes a direction is predicted
    far off without it and raises that cost instead.
    """
    def msac(fund):
        e = _residuals(fund, p1, p2, lifted)
        return float(np.minimum(e * e, threshold ** 2).sum())

    idx = np.flatnonzero(use)
    fit = fit_hyperbolic(p1[idx], p2[idx], spec)
    cost = msac(fit.fundamental)
    for _ in range(max_drops):
        loo = np.abs(fit.residuals) / np.maximum(1 - fit.leverage, 1e-12)
        order = [k for k in np.argsort(-loo)[:candidates] if loo[k] > factor * threshold]
        if not order or len(idx) - 1 <= spec.rank * sum(spec.shape):
            break
        trials = []
        for k in order:
            keep = np.delete(idx, k)
            f2 = fit_hyperbolic(p1[keep], p2[keep], spec)
            trials.append((msac(f2.fundamental), keep, f2))
        c2, keep, f2 = min(trials, key=lambda t: t[0])
        if c2 >= cost:
            break
        cost, idx, fit = c2, keep, f2
    return fit.fundamental


def _ransac_by_proxy(p1, p2, spec, threshold, confidence, max_iterations, local_samples, seed,
                     progress, cancel) -> RansacResult:
    k1, k2 = _PROXY.get(spec.kind1, spec.kind1), _PROXY.get(spec.kind2, spec.kind2)
    proxy = ransac_fundamental(p1, p2, k1, k2, threshold=4 * threshold, confidence=confidence,
                               max_iterations=max_iterations, local_samples=local_samples,
                               seed=seed, progress=progress, cancel=cancel)
    lifted = (lift(p1, spec.lift1), lift(p2, spec.lift2))
    inl, fund, best = proxy.inliers, None, None
    for thr in (2 * threshold, threshold, threshold):  # shrink from the proxy's 4 thresholds
        if inl.sum() < spec.min_n:
            if best is not None:  # this round lost the consensus: keep the best so far
                break
            raise Degenerate(f"RANSAC found no consensus of {spec.min_n} correspondences for "
                             f"{spec.name}")
        use = informative(fund, p1, p2, lifted, inl) if fund is not None else inl
        if spec.rank >= 3 and use.sum() > spec.rank * sum(spec.shape):
            fund = _fit_hyperbolic_robust(p1, p2, spec, use, thr, lifted)
        else:
            use &= ~leverage_outliers(p1, p2, spec, use, thr, lifted)
            fund = estimate_fundamental(p1[use], p2[use], spec, check_degenerate=False)
        e = _residuals(fund, p1, p2, lifted)
        inl = e < thr
        cost = float(np.minimum(e * e, threshold ** 2).sum())  # MSAC at the final threshold
        if best is None or cost < best[0]:
            best = (cost, fund, e)
    _, fund, e = best
    return RansacResult(fund, e < threshold, e, proxy.iterations, float(threshold),
                        proxy.converged)


def local_optimisation(fund, cost, inliers, fit, score, rng, min_n: int, samples: int,
                       informative_of, refits: int = 3):
    """Chum's LO step of LO-RANSAC from a new best hypothesis → (fund, cost, inliers).

    From its consensus, ``samples`` non-minimal samples (half the consensus, at most 4 ×
    the minimal size ``min_n``) are fitted and each is refitted up to ``refits`` times on
    its own informative consensus while its cost falls. A minimal sample's F lies near
    one basin of the cost; the non-minimal fits explore that basin and escape a
    consensus that a few wrong matches bend, which the refits alone keep.
    ``fit(idx) -> Fundamental | None``, ``score(fund) -> (MSAC cost, (N,) inliers)``,
    ``informative_of(fund, inliers) -> (N,) bool`` are the caller's estimator.
    """
    def refit(f, c, inl):
        for _ in range(refits):
            if inl.sum() <= min_n:
                break
            f2 = fit(np.flatnonzero(informative_of(f, inl)))
            if f2 is None:
                break
            c2, i2 = score(f2)
            if c2 >= c:
                break
            f, c, inl = f2, c2, i2
        return f, c, inl

    fund, cost, inliers = refit(fund, cost, inliers)
    idx = np.flatnonzero(inliers)
    k = min(len(idx) // 2, 4 * min_n)
    if k <= min_n:
        return fund, cost, inliers
    for _ in range(samples):
        f2 = fit(rng.choice(idx, k, replace=False))
        if f2 is None:
            continue
        f2, c2, i2 = refit(f2, *score(f2))
        if c2 < cost:
            fund, cost, inliers = f2, c2, i2
    return fund, cost, inliers


def _final_fit(best_f, best_in, p1, p2, spec, threshold, lifted, fit, rounds: int = 3):
    """The full estimate (rank, Sampson refinement) on the informative inliers of the
    search's best, then refitted on its own inliers while the MSAC cost of the exact
    curve distances falls → (fund, (N,) residuals px). A first fit that loses a tenth of
    the consensus is refused (the search's best is kept)."""
    t2 = threshold ** 2
    fund, e, cost, inl = best_f, _residuals(best_f, p1, p2, lifted), np.inf, best_in
    for k in range(rounds):
        use = informative(fund, p1, p2, lifted, inl)
        use &= ~leverage_outliers(p1, p2, spec, use, threshold, lifted)
        f2 = fit(np.flatnonzero(use))
        if f2 is None:
            break
        e2 = _residuals(f2, p1, p2, lifted)
        c2 = float(np.minimum(e2 * e2, t2).sum())
        if (k == 0 and (e2 < threshold).sum() < 0.9 * use.sum()) or c2 >= cost:
            break
        fund, e, cost, inl = f2, e2, c2, e2 < threshold
    return fund, e


class _Hypotheses:
    """A pair's correspondences in one global normalisation, computed once, so that
    batches of hypotheses F (in normalised coordinates) are scored by their Sampson
    distances (px) and consensus sets refit (:func:`estimate_fundamental`).

    p1, p2: (N, 2) px; spec: the pair; threshold: inlier bound (px). lifted: the lifted
    pixels; A_all: (N, m1·m2) design matrix in normalised coordinates; L1, L2: the
    lifted normalising transforms."""

    def __init__(self, p1, p2, spec: PairSpec, threshold: float):
        self.p1, self.p2, self.spec, self.threshold = p1, p2, spec, threshold
        self.lifted = (lift(p1, spec.lift1), lift(p2, spec.lift2))
        self.t2 = threshold ** 2
        self.T1, self.T2 = T1, T2 = normalising_transform(p1), normalising_transform(p2)
        self.L1, self.L2 = lift_transform(T1, spec.lift1), lift_transform(T2, spec.lift2)
        q1, q2 = homogeneous(p1) @ T1.T, homogeneous(p2) @ T2.T
        self.l1, self.l2 = lift_homogeneous(q1, spec.lift1), lift_homogeneous(q2, spec.lift2)
        self.J1, self.J2 = _lift_jacobian(q1, spec.lift1), _lift_jacobian(q2, spec.lift2)
        A_all = design_matrix(self.l1, self.l2)
        self.A_all = A_all[:, _AFFINE_ENTRIES] if spec.structure == "affine" else A_all

    def sampson(self, Fn):
        """(B, m1, m2) normalised hypotheses -> (B, N) Sampson errors, px (inf if undefined)."""
        l1, l2, J1, J2 = self.l1, self.l2, self.J1, self.J2
        u1 = np.einsum("bij,nj->bni", Fn, l2)
        u2 = np.einsum("bij,ni->bnj", Fn, l1)
        c = np.einsum("ni,bni->bn", l1, u1)
        g1 = np.einsum("nik,bni->bnk", J1, u1) * self.T1[0, 0]
        g2 = np.einsum("njk,bnj->bnk", J2, u2) * self.T2[0, 0]
        den = np.sqrt((g1 ** 2).sum(-1) + (g2 ** 2).sum(-1))
        with np.errstate(invalid="ignore", divide="ignore"):
            e = np.abs(c) / den
        return np.where(np.isfinite(e), e, np.inf)

    def score(self, fund):
        """(MSAC cost, inliers (N,) bool) of a Fundamental in pixel coordinates."""
        Fn = np.linalg.solve(self.L1.T, fund.F) @ np.linalg.inv(self.L2)
        e = self.sampson(Fn[None])[0]
        return np.minimum(e * e, self.t2).sum(), e < self.threshold

    def fit(self, idx, final=False):
        """The F of the correspondences ``idx``, or None when they are degenerate.

        Local optimisation stays linear so that it is cheap (and unconstrained for the
        rank-3 hyperbolic pairs, whose constrained fit is slow); the final fit has the
        rank constraint and the Sampson refinement."""
        try:
            return estimate_fundamental(self.p1[idx], self.p2[idx], self.spec,
                                        check_degenerate=False, refine=final,
                                        rank_constraint=final or self.spec.rank < 3)
        except (EpipolarError, np.linalg.LinAlgError):
            return None

    def informative(self, fund, inl):
        """(N,) bool: the inliers ``inl`` that constrain ``fund`` (:func:`informative`)."""
        return informative(fund, self.p1, self.p2, self.lifted, inl)


def required_iterations(inlier_ratio: float, sample_size: int, confidence: float) -> float:
    """Iterations for drawing one all-inlier sample with probability ``confidence``."""
    p = inlier_ratio ** sample_size
    if p <= 0:
        return np.inf
    if p >= 1:
        return 1.0
    return np.log(1 - confidence) / np.log1p(-p)


def ransac_fundamental(px1: np.ndarray, px2: np.ndarray, kind1: str | PairSpec,
                       kind2: str | None = None, *, threshold: float = 1.0,
                       confidence: float = 0.999, max_iterations: int = 20000,
                       local_samples: int = 15, seed: int | None = 0, progress=None,
                       cancel=None, use_proxy: bool = True) -> RansacResult:
    """LO-RANSAC estimate of the lifted F of a pair of kinds from (N,2) + (N,2) pixels.

    threshold: inlier bound on the epipolar distance (px). Hypotheses are drawn and
    scored in batches of 64 (batched SVD; Sampson distance, the first-order form of the
    combined curve distance); the final inliers and residuals use the exact curve
    distances. Calls ``progress(done, max_iterations, message)`` after every batch and
    raises :class:`core.jobs.Cancelled` when ``cancel`` is set.

    6-lifted para6 / division6 views (35-point minimal samples: 0.7³⁵ ≈ 4e-6) are
    searched with their 4-lift proxy pair (15-point samples, 4× the threshold, exact for
    division views, approximate for para views with skew or aspect ≠ 1); the 6-lift F is
    then fitted on the proxy consensus and re-scored with ``threshold`` (``use_proxy``).
    Hyperbolic views likewise, with a division-model 4-lift proxy (persp · division,
    11-point samples; the unified model's departure from a pinhole is close to a
    division-model distortion, the proxy explains hyperbolic data to about the noise),
    then the structured 6×6 fit of eq. 31 (:func:`core.epipolar.estimate.fit_hyperbolic`)
    without the wrong matches it bends to (:func:`_fit_hyperbolic_robust`). Of the
    refits at 2, 1 and 1 × ``threshold``, the one of least MSAC cost is returned.
    """
    spec = kind1 if isinstance(kind1, PairSpec) else pair_spec(kind1, kind2)
    p1, p2 = _check_pixels(px1, px2)
    if use_proxy and (spec.kind1 in _PROXY or spec.kind2 in _PROXY):
        return _ransac_by_proxy(p1, p2, spec, threshold, confidence, max_iterations,
                                local_samples, seed, progress, cancel)
    n, s = len(p1), spec.min_n
    if n < s:
        raise TooFewCorrespondences(f"{spec.name} needs at least {s} correspondences, got {n}")
    if not threshold > 0:
        raise ValueError("threshold must be positive")
    rng = np.random.default_rng(seed)
    hyp = _Hypotheses(p1, p2, spec, threshold)
    A_all, (m1, m2), L1, L2 = hyp.A_all, spec.shape, hyp.L1, hyp.L2
    rep = Reporter(progress, cancel, total=max_iterations)
    best_cost, best_in, best_f = np.inf, None, None
    bound, it, chunk = float(max_iterations), 0, 64
    while it < min(bound, max_iterations):
        b = int(min(chunk, max_iterations - it, max(1.0, np.ceil(bound - it))))
        idx = np.argsort(rng.random((b, n)), axis=1)[:, :s]
        V = np.linalg.svd(A_all[idx], full_matrices=True)[2][:, -1, :]
        if spec.structure == "affine":
            full = np.zeros((b, 9))
            full[:, _AFFINE_ENTRIES] = V
            V = full
        E = hyp.sampson(V.reshape(b, m1, m2))
        costs = np.minimum(E * E, hyp.t2).sum(axis=1)
        it += b
        k = int(np.argmin(costs))
        if costs[k] < best_cost:
            try:
                fund = Fundamental(L1.T @ V[k].reshape(m1, m2) @ L2, spec)
            except EpipolarError:
                fund = None
            if fund is not None:
                cost, inl = costs[k], E[k] < threshold
                fund, cost, inl = local_optimisation(fund, cost, inl, hyp.fit, hyp.score,
                                                     rng, s, local_samples, hyp.informative)
                best_cost, best_in, best_f = cost, inl, fund
                bound = required_iterations(inl.mean(), s, confidence)
        rep.done = it - b
        rep.step(f"RANSAC {spec.name}: {0 if best_in is None else int(best_in.sum())} inliers", b)
    rep.check()
    if best_in is None or best_in.sum() < s:
        raise Degenerate(f"RANSAC found no consensus of {s} correspondences for {spec.name}")
    final, e = _final_fit(best_f, best_in, p1, p2, spec, threshold, hyp.lifted,
                          lambda idx: hyp.fit(idx, final=True))
    inliers = e < threshold
    return RansacResult(final, inliers, e, it, float(threshold), bool(it >= bound))
