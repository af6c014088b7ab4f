"""The central self-calibration refined on every match (after the factorisation of §9.3).

Reference: docs/algorithms.md §9.3 (step 5) and §9.4 — the spec leaves the non-linear
refinement as an option ([I]); this is it for the central model.

Why: the factorisation estimates each circle's cone from that circle's matches alone,
through the azimuth equation (eq. 10.2) only. With partial or interpolated matches (a
chessboard covers a small sector of most circles) its K is far from rank 1 and the
radii, one per circle, are noisy. The refinement fits jointly, on the matches of every
view pair:

* the distortion centre c (2,) px;
* the ray angles θ (rad from the axis, any direction on the sphere: 90° and beyond
  included) at ``N_KNOTS`` image radii evenly spaced up to the outermost circle or
  further (``radius_px``; a smooth profile needs no knot per circle, and the angle,
  unlike tan θ, stays smooth through 90°), physical by construction: θ = 2 atan(u / 2)
  increases with u, which increases at the knots — log-slopes δ_k with
  u_k = u_{k-1} + e^{δ_k} (r̆_k - r̆_{k-1}), u_0 = 0 at r̆ = 0 — and stays below π
  (180°, the axis' far end) however far the outer knots run; u is interpolated by a
  cubic spline (u'' = 0 at the centre, θ being odd in r̆);
* one plane homography per view pair, H (3, 3): oriented unit rays of the first view →
  those of the second (``e2 ∝ H e1``, a positive factor: the ray–plane intersection and
  the motion, :mod:`.radial_pose`; rays of :func:`~.radial_pose.unit_rays`).

The residual of a match is its transfer error in the second image, px, to first order
(:func:`~.radial_pose.sphere_transfer`): the angle between ``H e1`` and e2 along the
meridian divided by the profile's slope θ'(r̆₂), and across it as an azimuth error times
r̆₂. It is invariant to the profile's free gauge (tan θ ↦ s tan θ, the "focal length"
of §9.3 step 5, absorbed by H), which a weak prior on mean(δ) fixes; a weaker one on the
differences of δ keeps knots without matches (a catadioptric image's centre) defined;
soft-L1 loss.

Starts (the refinement is local): the factorisation's angles made monotone by a weighted
odd cubic θ = a r̆ + b r̆³, and equidistant profiles θ = θ_max r̆ / r̆_n over a range
of fields of view (up to catadioptric ones, beyond 90°); each is refined briefly on a
subsample, the best on all.

Synopsis::

    ref = refine_central(pairs, fit, opts)        # RefinedCentral
    ref.centre, ref.profile, ref.homographies, ref.rms_px, ref.n_matches
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import least_squares
from scipy.sparse import coo_matrix, csr_matrix, hstack

from .errors import SelfCalibrationError
from .radial_pose import oriented_homography, sphere_transfer, unit_rays
from .radial_profile import Profile

#: Fields of view (deg, half-angle at the outermost circle) of the equidistant starts.
EQUIDISTANT_STARTS_DEG = (20.0, 45.0, 70.0, 85.0, 115.0, 150.0)
SMOOTH_WEIGHT = 0.01        # of the δ-difference prior, relative to the mean(δ) prior
N_KNOTS = 16
MAX_MATCHES = 2000          # per view pair and direction in the final fit …
MAX_TOTAL = 40000           # … and over all of them
START_MATCHES = 300         # per view pair and direction in the brief start fits
LOSS_SCALE_PX = 1.0         # soft-L1 scale
BEHIND_PX = 1e3             # residual of a match whose transferred ray points away
MAX_LOG_SLOPE = 5.0         # log(rad/px): θ' is capped at e^5 inside a trial step
MAD_TO_SIGMA = 1.4826       # median |N(0, 1)| → σ


@dataclass(frozen=True)
class RefinedCentral:
    """centre (2,) px; profile: central, cone radii at the factorisation's circle radii
    up to the free gauge; homographies (P, 3, 3) first → second view (unit rays);
    rms_px: RMS transfer error in the second image of the matches within 3 × the loss
    scale; inlier_fraction: their share; n_matches: matches used; start: which start won;
    truncated_px: the RMS of every used match's transfer error capped at 3 × the loss
    scale (the centre search's score, :func:`~.radial_centre.transfer_score`); knots
    (K,) px and log_slopes (K,): the fitted profile's parameters (a warm start of
    another fit); data: the matches it was fitted on (:func:`centre_response`)."""

    centre: np.ndarray
    profile: Profile
    homographies: np.ndarray
    rms_px: float
    inlier_fraction: float
    n_matches: int
    start: str
    truncated_px: float
    knots: np.ndarray
    log_slopes: np.ndarray
    data: "_Matches | None" = field(default=None, repr=False, compare=False)


@dataclass
class _Matches:
    """Matches of all pairs, (N, 2) px in the first and second view of their pair; the
    polar coordinates of both about the last few centres asked for, with the profile's
    spline basis there (the finite differences of the profile and homography
    parameters reuse them)."""

    first: np.ndarray
    second: np.ndarray
    pair: np.ndarray
    _cache: dict = field(default_factory=dict)

    def polar(self, centre: np.ndarray, aspect: float, knots: np.ndarray) -> tuple[np.ndarray, ...]:
        """(r̆1, θ1, r̆2, θ2) (N,) each, px and rad, about ``centre``, and the basis of
        u (:func:`_basis`) at r̆1, r̆2 and of u' at r̆2, (N, K + 1) each."""
        key = (float(centre[0]), float(centre[1]), aspect, len(knots), float(knots[-1]))
        if key not in self._cache:
            if len(self._cache) >= 3:                        # the point and the centre's two steps
                self._cache.pop(next(iter(self._cache)))
            r1, t1 = _polar(self.first, centre, aspect)
            r2, t2 = _polar(self.second, centre, aspect)
            b = _basis(knots)
            self._cache[key] = (r1, t1, r2, t2, b(r1), b(r2), b(r2, 1))
        return self._cache[key]


def _gather(pairs, radii_max: float, centre, cap: int, seed: int) -> _Matches:
    """Both directions of every pair (one when the pair has no second direction) as
    first → second matches within ``radii_max`` of the centre in both views, at most
    ``cap`` per pair and direction."""
    rng = np.random.default_rng(seed)
    c = np.asarray(centre, float)
    a_all, b_all, k_all = [], [], []
    for k, pr in enumerate(pairs):
        same = pr.back_first is pr.first                    # no second direction given
        for a, b in ((pr.first, pr.second),) if same else ((pr.first, pr.second), (pr.back_first, pr.back_second)):
            ok = (np.linalg.norm(a - c, axis=1) < radii_max) & (np.linalg.norm(b - c, axis=1) < radii_max)
            idx = np.flatnonzero(ok)
            if len(idx) > cap:
                idx = np.sort(rng.choice(idx, cap, replace=False))
            a_all.append(a[idx])
            b_all.append(b[idx])
            k_all.append(np.full(len(idx), k))
    return _Matches(np.concatenate(a_all), np.concatenate(b_all), np.concatenate(k_all))


def _polar(px: np.ndarray, centre: np.ndarray, aspect: float) -> tuple[np.ndarray, np.ndarray]:
    d = px - centre
    d[:, 1] /= aspect
    return np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])


@dataclass(frozen=True)
class _Angles:
    """θ(r̆) rad = 2 atan(u(r̆) / 2): u the cubic spline through (0, 0) and the knots'
    cumulative angles (u'' = 0 at the centre, u odd in r̆). The map keeps θ ≈ u near the
    axis (θ - u = O(u³), θ stays odd) and bounds θ below π however far u runs: a ray
    cannot turn past the axis' far end (θ = 180°), where knots beyond the matches
    would otherwise drift."""

    u: CubicSpline

    def __call__(self, r, nu: int = 0) -> np.ndarray:
        u = self.u(r)
        return 2.0 * np.arctan(0.5 * u) if nu == 0 else self.u(r, 1) / (1.0 + 0.25 * u * u)


def _nodes(delta: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """u at 0 and at the knots (K + 1,): u_k = u_{k-1} + e^{δ_k} (r̆_k - r̆_{k-1})."""
    slopes = np.exp(np.minimum(delta, MAX_LOG_SLOPE))              # a wild trial step stays finite
    return np.concatenate([[0.0], np.cumsum(slopes * np.diff(np.concatenate([[0.0], knots])))])


def _basis(knots: np.ndarray) -> CubicSpline:
    """The spline of u as a linear map of its node values (K + 1,): evaluated at r̆ (N,)
    it gives (N, K + 1), u(r̆) = basis(r̆) @ nodes (a cubic spline is linear in its data;
    building one per evaluation of the residuals cost most of the fit)."""
    x = np.concatenate([[0.0], knots])
    return CubicSpline(x, np.eye(len(x)), bc_type=((2, np.zeros(len(x))), "not-a-knot"))


def _angles(knots: np.ndarray, delta: np.ndarray) -> _Angles:
    """The profile of log-slopes δ at the knots (see :func:`_nodes`)."""
    return _Angles(CubicSpline(np.concatenate([[0.0], knots]), _nodes(delta, knots), bc_type=((2, 0.0), "not-a-knot")))


def _log_slopes(knots: np.ndarray, theta: np.ndarray) -> np.ndarray | None:
    """δ (knots,) of a profile with angles θ (rad, increasing, < π) at the knots; None
    when it does not increase."""
    inc = np.diff(np.concatenate([[0.0], 2.0 * np.tan(0.5 * np.asarray(theta, float))]))
    return np.log(inc / np.diff(np.concatenate([[0.0], knots]))) if np.all(inc > 0) else None


def _unpack(x: np.ndarray, n_knots: int, n_pairs: int, centre=None):
    """(centre, δ, H) from the parameters; a given ``centre`` is held (not in x)."""
    if centre is not None:
        x = np.concatenate([centre, x])
    return x[:2], x[2:2 + n_knots], x[2 + n_knots:].reshape(n_pairs, 3, 3)


def _residuals(x, m: _Matches, knots, n_pairs, aspect, delta_ref, prior_w, fixed=None) -> np.ndarray:
    c, delta, H = _unpack(x, len(knots), n_pairs, fixed)
    r1, t1, r2, t2, B1, B2, dB2 = m.polar(c, aspect, knots)
    nodes = _nodes(delta, knots)
    u2 = B2 @ nodes
    h = np.einsum("nij,nj->ni", H[m.pair], unit_rays(2.0 * np.arctan(0.5 * (B1 @ nodes)), t1))
    radial, tangential = sphere_transfer(h, 2.0 * np.arctan(0.5 * u2), t2, r2, (dB2 @ nodes) / (1.0 + 0.25 * u2 * u2))
    bad = ~np.isfinite(radial) | ~np.isfinite(tangential)
    radial[bad] = BEHIND_PX
    tangential[bad] = BEHIND_PX
    norms = np.linalg.norm(H.reshape(n_pairs, 9), axis=1) - 1.0   # each H's scale is free
    return np.concatenate([radial, tangential, [prior_w * (delta.mean() - delta_ref)],
                           SMOOTH_WEIGHT * prior_w * np.diff(delta), norms])


def _jacobian(x, m: _Matches, knots, n_pairs, aspect, delta_ref, prior_w, fixed=None) -> csr_matrix:
    """Sparse. The centre's columns by forward differences (it moves every polar
    coordinate); the profile's and the homographies' by the chain rule through the
    transfer, whose derivatives by h = H e1 and by θ2, θ'2 are forward differences of
    :func:`~.radial_pose.sphere_transfer` alone (stepping every parameter through the
    whole residual cost 25 evaluations per Jacobian). Each data residual depends on the
    centre, the profile and its own pair's H only; the trust-region steps are solved by
    LSMR on the sparse matrix (a dense SVD of it dominated the cost with many pairs)."""
    args = (m, knots, n_pairs, aspect, delta_ref, prior_w, fixed)
    f0 = _residuals(x, *args)
    step = np.sqrt(np.finfo(float).eps)
    nc = 0 if fixed is not None else 2
    K, N = len(knots), len(m.pair)
    c, delta, H = _unpack(x, K, n_pairs, fixed)
    centre_cols = np.empty((len(f0), nc))
    for j in range(nc):
        xp = x.copy()
        xp[j] += step * max(1.0, abs(x[j]))
        centre_cols[:, j] = (_residuals(xp, *args) - f0) / (xp[j] - x[j])
    r1, t1, r2, t2, B1, B2, dB2 = m.polar(c, aspect, knots)
    nodes = _nodes(delta, knots)
    u1, u2, du2 = B1 @ nodes, B2 @ nodes, dB2 @ nodes
    w1, w2 = 1.0 / (1.0 + 0.25 * u1 * u1), 1.0 / (1.0 + 0.25 * u2 * u2)
    th1, th2, dth2 = 2.0 * np.arctan(0.5 * u1), 2.0 * np.arctan(0.5 * u2), du2 * w2
    e1 = unit_rays(th1, t1)
    Hm = H[m.pair]
    h = np.einsum("nij,nj->ni", Hm, e1)

    def transfer(hh, a, da):
        return np.concatenate(sphere_transfer(hh, a, t2, r2, da))

    base = transfer(h, th2, dth2)
    d_h = []
    for i in range(3):
        hp = h.copy()
        hp[:, i] += step
        d_h.append((transfer(hp, th2, dth2) - base) / step)
    d_th2 = (transfer(h, th2 + step, dth2) - base) / step
    d_dth2 = (transfer(h, th2, dth2 * (1.0 + step)) - base) / (step * np.concatenate([dth2, dth2]))
    two = lambda v: np.concatenate([v, v])                                   # per match → both rows
    de1 = np.column_stack([np.cos(th1) * np.cos(t1), np.cos(th1) * np.sin(t1), -np.sin(th1)])
    Hde = np.einsum("nij,nj->ni", Hm, de1)
    d_th1 = sum(d_h[i] * two(Hde[:, i]) for i in range(3))
    d_nodes = (d_th1 * two(w1))[:, None] * np.vstack([B1, B1]) \
        + (d_th2 * two(w2) - d_dth2 * two(du2 * 0.5 * u2 * w2 * w2))[:, None] * np.vstack([B2, B2]) \
        + (d_dth2 * two(w2))[:, None] * np.vstack([dB2, dB2])
    grow = np.exp(np.minimum(delta, MAX_LOG_SLOPE)) * np.diff(np.concatenate([[0.0], knots])) * (delta < MAX_LOG_SLOPE)
    d_delta = d_nodes @ (np.tril(np.ones((K + 1, K)), -1) * grow)            # nodes_k = Σ_{i<k} grow_i
    bad = ~np.isfinite(base) | ~np.isfinite(d_delta).all(axis=1)
    d_delta[bad] = 0.0
    priors = np.zeros((K + n_pairs, K))
    priors[0] = prior_w / K
    priors[np.arange(1, K), np.arange(K - 1)] = -SMOOTH_WEIGHT * prior_w
    priors[np.arange(1, K), np.arange(1, K)] = SMOOTH_WEIGHT * prior_w
    dense = np.hstack([centre_cols, np.vstack([d_delta, priors])])
    head = nc + K
    rows = np.arange(2 * N)
    vals, cols = [], []
    for i in range(3):
        for j in range(3):
            v = d_h[i] * two(e1[:, j])
            v[bad] = 0.0
            vals.append(v)
            cols.append(head + 9 * two(m.pair) + 3 * i + j)
    Hf = H.reshape(n_pairs, 9)
    vals.append((Hf / np.linalg.norm(Hf, axis=1, keepdims=True)).ravel())      # the norm rows
    cols.append(head + np.arange(9 * n_pairs))
    prow = 2 * N + K + np.repeat(np.arange(n_pairs), 9)
    J = coo_matrix((np.concatenate(vals), (np.concatenate([np.tile(rows, 9), prow]), np.concatenate(cols))),
                   shape=(len(f0), len(x)))
    return hstack([csr_matrix(dense), J.tocsc()[:, head:]], format="csr")


def _params(ref: RefinedCentral) -> np.ndarray:
    return np.concatenate([ref.centre, ref.log_slopes, ref.homographies.ravel()])


def point_noise(ref: RefinedCentral, aspect: float = 1.0) -> float:
    """px: the noise σ per coordinate of the matched points, from the residuals of the
    free-centre fit ``ref``: each residual standardised by its predicted standard
    deviation per unit noise (the norm of its derivatives by its two points'
    coordinates: a transfer residual carries the noise of both points, amplified by the
    transfer), then the median absolute deviation (robust to the outliers the loss
    discounts) corrected for the parameters the data determine (all but each
    homography's scale and the profile's gauge)."""
    m, knots, n_pairs = ref.data, ref.knots, len(ref.homographies)
    x = _params(ref)
    args = (knots, n_pairs, aspect, 0.0, 0.0)
    n2 = 2 * len(m.pair)
    f0 = _residuals(x, m, *args)[:n2]
    h = 1e-4                                                        # px
    var = np.zeros(n2)
    for which in (0, 1):
        for ax in (0, 1):
            pts = [m.first.copy(), m.second.copy()]
            pts[which][:, ax] += h
            var += ((_residuals(x, _Matches(pts[0], pts[1], m.pair), *args)[:n2] - f0) / h) ** 2
    ok = var > 0
    free = n2 - (len(x) - n_pairs - 1)
    if ok.sum() < 2 or free <= 0:
        return float("nan")
    return float(MAD_TO_SIGMA * np.median(np.abs(f0[ok]) / np.sqrt(var[ok])) / np.sqrt(free / n2))


def centre_response(ref: RefinedCentral, moves: list[tuple[np.ndarray, np.ndarray]],
                    aspect: float = 1.0) -> tuple[np.ndarray, np.ndarray] | None:
    """The free-centre fit ``ref``'s centre, linearised at its solution (Gauss–Newton).

    moves: displacements (first, second) (N, 2) px of the rows of ``ref.data``. Returns
    (shifts (M, 2) px: the centre's first-order response to each move, δx = -(JᵀJ)⁻¹ Jᵀ δf
    with δf the residuals' exact change at the solution; naive (2, 2) px²: the centre's
    covariance were the residual components independent with one variance
    ``truncated_px``² / 2, as the transfer score's χ² takes them, σ² (JᵀJ)⁻¹). J: the
    fit's Jacobian, priors included. None when JᵀJ is singular."""
    m, x, n_pairs = ref.data, _params(ref), len(ref.homographies)
    args = (ref.knots, n_pairs, aspect, float(ref.log_slopes.mean()), float(np.sqrt(len(m.pair))))
    J = _jacobian(x, m, *args)
    try:
        Y = np.linalg.solve((J.T @ J).toarray(), np.eye(len(x))[:, :2])          # (P, 2)
    except np.linalg.LinAlgError:
        return None
    f0 = _residuals(x, m, *args)
    A = (J @ Y).T                                                                  # (2, R)
    shifts = np.array([-A @ (_residuals(x, _Matches(m.first + a, m.second + b, m.pair), *args) - f0)
                       for a, b in moves])
    return shifts.reshape(len(moves), 2), 0.5 * ref.truncated_px ** 2 * Y[:2]


def _fit(x0, m: _Matches, knots, n_pairs, aspect, max_nfev, fix_centre: bool) -> tuple[np.ndarray, float]:
    """Least squares from the full parameter vector x0 (centre first); returns the full
    solution and its cost."""
    delta_ref = float(_unpack(x0, len(knots), n_pairs)[1].mean())
    fixed = x0[:2] if fix_centre else None
    args = (m, knots, n_pairs, aspect, delta_ref, float(np.sqrt(len(m.pair))), fixed)
    sol = least_squares(_residuals, x0[2:] if fix_centre else x0, args=args, loss="soft_l1",
                        f_scale=LOSS_SCALE_PX, max_nfev=max_nfev, x_scale="jac", method="trf",
                        jac=_jacobian, tr_solver="lsmr", ftol=1e-12, xtol=1e-12)
    return (np.concatenate([x0[:2], sol.x]) if fix_centre else sol.x), float(sol.cost)


def _start_homographies(m: _Matches, c, knots, delta, n_pairs, aspect) -> np.ndarray | None:
    f = _angles(knots, delta)
    out = []
    for k in range(n_pairs):
        sel = m.pair == k
        if sel.sum() < 8:
            return None
        r1, t1 = _polar(m.first[sel], c, aspect)
        r2, t2 = _polar(m.second[sel], c, aspect)
        out.append(oriented_homography(unit_rays(f(r1), t1), unit_rays(f(r2), t2)))
    return np.array(out)


def _starts(fit_profile: Profile | None, knots: np.ndarray, weights: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """(name, log-slopes δ at the knots) of every start (see the module docstring)."""
    out = []
    if fit_profile is not None:
        R = fit_profile.radii_px                        # the factorisation's circles
        A = np.column_stack([R, R ** 3]) * np.sqrt(weights)[:, None]
        a, b = np.linalg.lstsq(A, fit_profile.theta * np.sqrt(weights), rcond=None)[0]
        th = a * knots + b * knots ** 3
        delta = _log_slopes(knots, th) if th[-1] < np.pi else None
        if delta is not None:
            out.append(("factorisation (odd cubic)", delta))
    for deg in EQUIDISTANT_STARTS_DEG:
        out.append((f"equidistant {deg:.0f}°", _log_slopes(knots, np.radians(deg) * knots / knots[-1])))
    return out


def refine_central(pairs, profile: Profile | None, centre, circle_counts=None, aspect: float = 1.0,
                   fix_centre: bool = False, radius_px: float | None = None, seed: int = 0,
                   max_nfev: int = 200, warm: RefinedCentral | None = None,
                   max_matches: int = MAX_MATCHES) -> RefinedCentral:
    """Refine a central factorisation (``profile`` at ``centre``) on every match of
    ``pairs`` (list of :class:`~.radial.ViewPair`, not only those the factorisation
    used); profile None: from the equidistant starts alone (no factorisation), knots up
    to ``radius_px`` (then required); circle_counts (n,): matches per circle, the weights
    of the odd-cubic start (default equal); fix_centre: hold the distortion centre (a
    centre the user chose, or a candidate of the centre search); radius_px: the
    outermost knot (default: the factorisation's outermost circle) — matches beyond it
    are not used, and the profile is returned at the factorisation's radii and at the
    knots beyond them; max_nfev: evaluations of the final fit on all matches; warm: a
    fit at a nearby centre (the centre search's neighbouring candidate) whose profile
    (resampled at the knots) and homographies are the only start — no multi-start;
    max_matches: per pair and direction (a subsample for a cheap fit).

    Raises SelfCalibrationError when no start gives a finite fit or a pair has fewer
    than 8 matches inside the outermost circle.
    """
    if profile is None:
        if radius_px is None or not radius_px > 0:
            raise SelfCalibrationError("a refinement without a factorisation needs its outermost radius")
        radii, outer = np.zeros(0), float(radius_px)
    else:
        if profile.kind != "central":
            raise SelfCalibrationError("the refinement is for a central profile")
        radii = np.asarray(profile.radii_px, float)
        if len(radii) < 3:
            raise SelfCalibrationError("the refinement needs at least 3 circles")
        outer = radii[-1] if radius_px is None else max(float(radius_px), radii[-1])
    knots = outer * np.arange(1, N_KNOTS + 1) / N_KNOTS
    radii = np.concatenate([radii, knots[knots > radii[-1]]]) if len(radii) else knots
    c0 = np.asarray(centre, float)
    w = None if profile is None else \
        (np.ones(len(profile.radii_px)) if circle_counts is None else np.asarray(circle_counts, float))
    n = len(pairs)
    cap = max(START_MATCHES, min(max_matches, MAX_TOTAL // (2 * n)))
    if warm is not None:
        return _warm_fit(pairs, warm, c0, knots, radii, n, aspect, cap, seed, max_nfev, fix_centre)
    small = _gather(pairs, knots[-1], c0, min(START_MATCHES, cap), seed)
    best = None
    for name, delta in _starts(profile, knots, w):
        H = _start_homographies(small, c0, knots, delta, n, aspect)
        if H is None:
            raise SelfCalibrationError("a view pair has fewer than 8 matches inside the outermost circle")
        x, cost = _fit(np.concatenate([c0, delta, H.ravel()]), small, knots, n, aspect, 20, fix_centre)
        if np.isfinite(cost) and (best is None or cost < best[1]):
            best = (x, cost, name)
    if best is None:
        raise SelfCalibrationError("the central refinement found no start")
    full = _gather(pairs, knots[-1], c0, cap, seed)
    x, _ = _fit(best[0], full, knots, n, aspect, max_nfev, fix_centre)
    return _result(x, full, knots, radii, n, aspect, best[2], fix_centre)


def _warm_fit(pairs, warm: RefinedCentral, c0, knots, radii, n_pairs, aspect, cap, seed, max_nfev,
              fix_centre) -> RefinedCentral:
    """The fit started from ``warm``'s profile (its angles at ``knots``) and homographies."""
    if len(warm.homographies) != n_pairs:
        raise SelfCalibrationError("a warm start must come from the same view pairs")
    delta = _log_slopes(knots, _angles(warm.knots, warm.log_slopes)(knots))
    if delta is None:
        raise SelfCalibrationError("the warm start's profile does not increase at these knots")
    full = _gather(pairs, knots[-1], c0, cap, seed)
    x, _ = _fit(np.concatenate([c0, delta, warm.homographies.ravel()]), full, knots, n_pairs, aspect,
                max_nfev, fix_centre)
    return _result(x, full, knots, radii, n_pairs, aspect, f"warm ({warm.start})", fix_centre)


def _result(x, m: _Matches, knots, radii, n_pairs, aspect, start: str, fix_centre: bool) -> RefinedCentral:
    c, delta, H = _unpack(x, len(knots), n_pairs)
    res = _residuals(x, m, knots, n_pairs, aspect, 0.0, 0.0)[:2 * len(m.pair)]
    e = np.hypot(res[:len(m.pair)], res[len(m.pair):])
    inl = e < 3 * LOSS_SCALE_PX
    rms = float(np.sqrt(np.mean(e[inl] ** 2))) if inl.any() else float("nan")
    trunc = float(np.sqrt(np.mean(np.minimum(e, 3 * LOSS_SCALE_PX) ** 2)))
    return RefinedCentral(c.copy(), Profile.from_angles(radii, _angles(knots, delta)(radii)), H.copy(), rms,
                          float(inl.mean()), len(m.pair), start, trunc, knots.copy(), delta.copy(), m)
