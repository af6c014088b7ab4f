"""Flow curves of one motion from its image sequence (docs/algorithms.md §8).

Synopsis::

    from core.selfcal.flow import motion_flow, motion_flows
    rot1 = motion_flow(images, "rotation", "rot1")       # MotionFlow: curves, centre, theta
    rot2 = motion_flow(images2, "rotation", "rot2", seeds=[rot1.centre])   # a chain through p₁
    rot1, rot2, tr = motion_flows([(im1, "rotation", "rot1"), (im2, "rotation", "rot2"),
                                   (im3, "translation", "tr")])  # each rotation seeded by the other's centre
    flows = step_flows(images)                            # checked dense flows of pairs (0, k)
    chains = hop_chains(starts, [f.forward for f in flows], close=True)

**Input.** ``images``: K ≥ 2 frames (grey or BGR, one size) of one motion taken at a
constant step (the same rotation angle, or the same translation direction, between
consecutive frames). Frame pair (0, k) is then a k-step motion; its DIS flow
(:func:`.matching.two_way_flow`) is kept where it is forward–backward consistent
(``fb_tol`` px) and the image is textured (:class:`StepFlow`, NaN elsewhere). A pure
rotation's flow is the same between any two frames k steps apart, so these k-step flows
apply at every hop.

**Hop chains.** From a start pixel p₀, p_{j} = p_{j−1} + F₁(p_{j−1}) (F_k: the k-step
flow, bilinearly interpolated). *Fusion* (rotations): p_j is the consensus of the estimates
p_{j−k} + F_k(p_{j−k}), k = 1 … m (m = min(K − 1, ``max_fused``)): the mean of the
largest group within ``FUSE_AGREE`` px of one of them (large motions defeat DIS, and a
wrong flow can still be forward–backward consistent, so a lone estimate is dropped),
which cuts the drift of long chains and rejects single bad hops. Translations: the
depth changes from hop to hop, so the k-step flows do not predict hops; they *densify*
the curve instead (the points p_n + F_k(p_n), ordered along the chain; the curve is then
no longer a hop chain, ``hops=False``).
With the focus of expansion in the image, chains also start in pairs on both sides of
it (:func:`foe_starts`) and each pair is joined into one whole curve through the FOE
(a half-line would cut a circle about a nearby rotation centre only once: no chord).
Gaps of the flow (untextured or inconsistent areas) up to ``fill_px`` across are
bridged by interpolation (rotations; :func:`fill_gaps`). A chain stops where the flow
is unknown (untextured, inconsistent), where it leaves the image,
where hops shrink below ``MIN_HOP`` px (``MIN_HOP_TRANSLATION`` for translations), at a
rotation hop that does not follow the previous one (more than ``HOP_RATIO`` times longer
or shorter, or turning back: a mismatch, :func:`_smooth_hop`), or after ``max_hops``. Open chains are extended
backwards with the backward flows.

**Closed curves.** A rotation chain closes when, having turned by 1.5π–2.5π, its hop
j−1 → j crosses the line through p₀ normal to the first hop, within half a hop of p₀;
the hop count is N = j − 1 + t, t ∈ [0, 1) the crossing's position on that last hop
(the interpolated last hop), and Θ =
2π / N per hop, averaged over every closed chain after dropping counts more than
3 robust σ from the median (:func:`theta_from_hop_counts`).

**Centre pixel.** The flow's fixed point (:func:`.flow_centre.flow_fixed_point`: an
affine fit of F₁ about its smallest value, iterated). When the flow does not
vanish in the textured area: for a rotation, the common centre of the closed curves'
ellipses extrapolated to zero size (ellipse centres drift ∝ size² from the axis pixel
for a pinhole), for a translation the least-squares intersection of the curves' lines
near it (the focus of expansion); None outside the image.

**Tracing.** A translation's MotionFlow carries its checked flows of the largest frame
step (``tracing``), through which :mod:`.flow_traced` traces the curves the
4-translation construction needs.

**Fits.** :func:`.flow_fit.fit_curve` (ellipse / line / spline by its rule). Curves
shorter than ``MIN_PIXELS`` are dropped, and so is a curve whose start pixel lies within
``step / 4`` px of a longer curve (two starts on one flow curve).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from core.jobs import Reporter

from .errors import SelfCalibrationError
from .flow_curves import MOTION_KINDS, FlowCurve, MotionFlow
from .flow_centre import flow_fixed_point, rotation_centre, translation_centre
from .flow_fit import fit_curve
from .matching import check_pair, flow_at, grid_pixels, two_way_flow, valid_area

MIN_HOP = 0.02            # px: a chain whose hops are shorter has converged (a fixed point)
MIN_HOP_TRANSLATION = 0.25  # px: the same for translations (hops shrink slowly towards the FOE)
FUSE_AGREE = 1.0          # px: a k-step estimate further from the one-step one is a mismatch
MIN_PIXELS = 6            # pixels of the shortest curve kept (enough for every fit)
HOP_RATIO = 2.0           # consecutive rotation hops differing more in length are a mismatch


@dataclass(frozen=True)
class StepFlow:
    """The checked dense flows of frame pair (0, k): forward (frame 0 → k) and backward
    (k → 0), (H, W, 2) float32 px, NaN where inconsistent or untextured and not filled;
    measured: (H, W) bool, the forward flow was matched there (not filled)."""

    k: int
    forward: np.ndarray
    backward: np.ndarray
    measured: np.ndarray


@dataclass(frozen=True)
class Chain:
    """A hop chain: pixels (n, 2) from its start; hop_count: N of a closed chain, else None."""

    pixels: np.ndarray
    hop_count: float | None = None


def check_images(images) -> list[np.ndarray]:
    """The frames of a sequence as grey uint8 (H, W), at least two, all one size."""
    frames = list(images)
    if len(frames) < 2:
        raise SelfCalibrationError(f"a motion needs at least 2 frames, got {len(frames)}")
    return [check_pair(frames[0], f)[1] for f in frames]


def checked_flow(a: np.ndarray, f_ab: np.ndarray, f_ba: np.ndarray, fb_tol: float) -> np.ndarray:
    """f_ab (H, W, 2) with NaN where a is not textured or the round trip misses by ≥ fb_tol px."""
    h, w = a.shape
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    p = np.column_stack([u.ravel(), v.ravel()])
    q = p + f_ab.reshape(-1, 2)
    fb = np.linalg.norm(q + flow_at(f_ba, q) - p, axis=1)
    bad = ~(fb < fb_tol) | ~valid_area(a, margin=2).ravel()
    out = f_ab.reshape(-1, 2).copy()
    out[bad] = np.nan
    return out.reshape(h, w, 2)


def fill_gaps(flow: np.ndarray, img: np.ndarray, gap_px: float) -> np.ndarray:
    """flow (H, W, 2) with its unknown pixels within about gap_px / 2 of known ones filled
    by normalised Gaussian convolution (σ = gap_px / 2), where img is not dark (a pixel
    outside a lens's image circle has no ray to move)."""
    if gap_px <= 0:
        return flow
    ok = np.isfinite(flow).all(axis=2)
    sigma = gap_px / 2
    weight = cv2.GaussianBlur(ok.astype(np.float32), (0, 0), sigma)
    total = cv2.GaussianBlur(np.where(ok[..., None], flow, 0).astype(np.float32), (0, 0), sigma)
    fill = ~ok & (weight > 0.1) & valid_area(img, min_contrast=0.0, margin=2)
    out = flow.copy()
    out[fill] = total[fill] / weight[fill, None]
    return out


def step_flows(images, fb_tol: float = 0.5, max_fused: int = 4, fill_px: float = 0.0,
               reporter: Reporter | None = None) -> list[StepFlow]:
    """Checked flows of pairs (0, k), k = 1 … min(K − 1, max_fused), with gaps up to
    about fill_px filled (:func:`fill_gaps`)."""
    frames = check_images(images)
    if not (np.isfinite(fb_tol) and fb_tol > 0) or int(max_fused) < 1 or not 0 <= fill_px <= 1000:
        raise SelfCalibrationError("fb_tol must be > 0 px, max_fused ≥ 1 and fill_px in [0, 1000] px")
    out = []
    for k in range(1, min(len(frames) - 1, int(max_fused)) + 1):
        f, b = two_way_flow(frames[0], frames[k])
        fwd = checked_flow(frames[0], f, b, fb_tol)
        out.append(StepFlow(k, fill_gaps(fwd, frames[0], fill_px),
                            fill_gaps(checked_flow(frames[k], b, f, fb_tol), frames[k], fill_px),
                            np.isfinite(fwd).all(axis=2)))
        if reporter is not None:
            reporter.step(f"flow of frames 0 → {k}")
    if np.isfinite(out[0].forward[..., 0]).mean() < 0.01:
        raise SelfCalibrationError("no consistent flow between frames 0 and 1: no texture, or the motion is too large")
    return out


def _fused_step(recent: np.ndarray, flows) -> np.ndarray:
    """The next hop of chains whose last m pixels are recent (M, m, 2), from the estimates
    recent[:, −k] + F_k(recent[:, −k]), k = 1 … m: the mean of the largest group within
    ``FUSE_AGREE`` px of one of them (ties: the fewest steps); NaN when the one-step
    estimate is unknown."""
    E = np.stack([recent[:, -k] + flow_at(F, recent[:, -k]) for k, F in enumerate(flows[:recent.shape[1]], 1)])
    near = np.linalg.norm(E[:, None] - E[None], axis=3) <= FUSE_AGREE         # (m, m, M)
    best = np.argmax(near.sum(axis=1), axis=0)                                  # (M,)
    w = near[best, :, np.arange(len(best))].T.astype(float)                     # (m, M)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.nansum(np.where(w[..., None] > 0, E, 0.0), axis=0) / w.sum(axis=0)[:, None]
    out[~np.isfinite(E[0]).all(axis=1)] = np.nan
    return out


def _closing(p0, d0, a, b, turned, hop0):
    """(closed (M,) bool, t (M,)) for the hop a → b of each chain: it crosses the line
    through p₀ (M, 2) normal to the first hop d₀ (M, 2) forwards, at t ∈ [0, 1) of the
    hop, within half a first hop of p₀, after turning by 1.5π–2.5π."""
    n = d0 / np.maximum(np.linalg.norm(d0, axis=1, keepdims=True), 1e-18)
    sa, sb = np.einsum("ij,ij->i", a - p0, n), np.einsum("ij,ij->i", b - p0, n)
    cross = (sa < 0) & (sb >= 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(cross, sa / (sa - sb), 0.0)
    near = np.linalg.norm(a + t[:, None] * (b - a) - p0, axis=1) <= 0.5 * hop0
    return cross & near & (np.abs(turned) >= 1.5 * np.pi), t


def _smooth_hop(d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """(M,) bool: hop d1 (M, 2) follows hop d0 (M, 2) of a rotation chain. Both are images
    of the same rotation at neighbouring pixels, so their lengths and directions differ by
    O(Θ) for a smooth camera; a hop more than ``HOP_RATIO`` times longer or shorter than
    the previous one, or turning back (negative dot product), is a mismatch (seen as jumps
    of ±3 hops where DIS fails near a fisheye's image circle)."""
    l0, l1 = np.linalg.norm(d0, axis=1), np.linalg.norm(d1, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (l1 <= HOP_RATIO * l0) & (l0 <= HOP_RATIO * l1) & (np.einsum("ij,ij->i", d0, d1) > 0)


def hop_chains(starts, flows, max_hops: int = 2000, close: bool = False, fuse: bool = True,
               min_hop: float = MIN_HOP) -> list[Chain]:
    """Hop chains from start pixels (M, 2) through k-step flows ``flows`` [F₁, F₂, …]
    (each (H, W, 2)); fused (the consensus of the k-step estimates, module docstring)
    when ``fuse``, else F₁ only. close: detect closed chains (rotations) and stop them
    there. A chain also stops at a hop shorter than min_hop px, and (rotations, ``close``)
    at a hop that does not follow the previous one (:func:`_smooth_hop`)."""
    if not 1 <= int(max_hops) <= 100000:
        raise SelfCalibrationError(f"max_hops must be in 1 … 100000, got {max_hops}")
    flows = list(flows) if fuse else list(flows)[:1]
    starts = np.asarray(starts, float).reshape(-1, 2)
    M, J = len(starts), int(max_hops)
    size = np.array(flows[0].shape[1::-1], float)                 # (W, H)
    P = np.full((M, J + 1, 2), np.nan)
    P[:, 0] = starts
    alive = np.isfinite(starts).all(axis=1)
    counts = np.full(M, np.nan)
    turned, hop0 = np.zeros(M), np.zeros(M)
    last = np.zeros(M, int)
    for j in range(1, J + 1):
        idx = np.flatnonzero(alive)
        if len(idx) == 0:
            break
        nxt = _fused_step(P[idx, max(0, j - len(flows)):j], flows)
        hop = np.linalg.norm(nxt - P[idx, j - 1], axis=1)
        ok = np.isfinite(hop) & (hop >= min_hop) & (nxt >= -0.5).all(axis=1) & (nxt <= size - 0.5).all(axis=1)
        if close and j >= 2:
            ok &= _smooth_hop(P[idx, j - 1] - P[idx, j - 2], nxt - P[idx, j - 1])
        P[idx[ok], j] = nxt[ok]
        last[idx[ok]] = j
        alive[idx[~ok]] = False
        idx, nxt = idx[ok], nxt[ok]
        if j == 1:
            hop0[idx] = hop[ok]
        elif close and len(idx):
            d0, d1 = P[idx, j - 1] - P[idx, j - 2], nxt - P[idx, j - 1]
            turned[idx] += np.arctan2(d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0], np.einsum("ij,ij->i", d0, d1))
            shut, t = _closing(P[idx, 0], P[idx, 1] - P[idx, 0], P[idx, j - 1], nxt, turned[idx], hop0[idx])
            counts[idx[shut]] = j - 1 + t[shut]
            alive[idx[shut]] = False
            alive[idx[np.abs(turned[idx]) > 2.5 * np.pi]] = False
    return [Chain(P[i, :last[i] + 1], None if np.isnan(counts[i]) else float(counts[i])) for i in range(M)]


def theta_from_hop_counts(counts) -> float | None:
    """Θ = 2π / N averaged over hop counts N, without those > 3 robust σ from the median."""
    n = np.asarray([c for c in counts if c is not None], float)
    if len(n) == 0:
        return None
    med = np.median(n)
    sigma = 1.4826 * np.median(np.abs(n - med))
    keep = np.abs(n - med) <= 3 * sigma + 1e-9 * med
    return float(np.mean(2 * np.pi / n[keep]))


def _arc_param(poly: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(m,) position of points (m, 2) along a polyline (n ≥ 2, 2): segment index + the
    fraction along the nearest segment (extrapolated beyond the ends)."""
    a, d = poly[:-1], np.diff(poly, axis=0)
    rel = pts[:, None, :] - a[None]
    t = np.einsum("mnk,nk->mn", rel, d) / np.maximum(np.einsum("nk,nk->n", d, d), 1e-18)
    tc = np.clip(t, 0, 1)
    dist = np.linalg.norm(rel - tc[..., None] * d[None], axis=2)
    i = np.argmin(dist, axis=1)
    ti = t[np.arange(len(pts)), i]
    ti = np.where((i == 0) & (ti < 0), ti, np.where((i == len(d) - 1) & (ti > 1), ti, np.clip(ti, 0, 1)))
    return i + ti


def _densify(pixels: np.ndarray, flows) -> np.ndarray:
    """A translation curve with the k-step (k ≥ 2) matches of its pixels, ordered along it."""
    extra = [pixels + flow_at(F, pixels) for F in flows[1:]]
    pts = np.vstack([pixels, *extra])
    pts = pts[np.isfinite(pts).all(axis=1)]
    return pts[np.argsort(_arc_param(pixels, pts), kind="stable")]


def _assemble(name: str, fwd: list[Chain], bwd: dict, pairs: int = 0) -> list[tuple[FlowCurve, np.ndarray, int]]:
    """(curve, its start pixel, start index) per start: a closed chain, or backward + forward
    chains; the first 2 · pairs starts are FOE ± ε u (:func:`foe_starts`), whose forward
    chains i and i + pairs are joined into one whole line through the FOE."""
    out = []
    for i in range(pairs):
        px = np.vstack([fwd[i + pairs].pixels[::-1], fwd[i].pixels])
        if min(len(fwd[i].pixels), len(fwd[i + pairs].pixels)) >= 2 and len(px) >= MIN_PIXELS:
            out.append((FlowCurve(px, name), fwd[i].pixels[0], i))
    for i, f in enumerate(fwd[2 * pairs:], 2 * pairs):
        if f.hop_count is not None:
            out.append((FlowCurve(f.pixels[:-1], name, closed=True, hop_count=f.hop_count), f.pixels[0], i))
            continue
        px = np.vstack([bwd[i].pixels[:0:-1], f.pixels])
        if len(px) >= MIN_PIXELS:
            out.append((FlowCurve(px, name), f.pixels[0], i))
    return out


def foe_starts(foe: np.ndarray, flow: np.ndarray, step: float) -> np.ndarray:
    """(2n, 2) start pixels FOE + r_j u_j, then FOE − r_j u_j (NaN where none fits): u_j n
    unit directions over half a turn (n ≈ π min(H, W) / (4 step) ≥ 6), r_j the first of
    step / 2 · 1.5^m px where the flow (H, W, 2) is known and ≥ 2 ``MIN_HOP_TRANSLATION``
    on both sides (near the FOE hops are too short to follow). Each pair's chains are the
    two halves of one translational flow curve through the FOE (its tangents there: ±u)."""
    n = max(6, int(round(np.pi * min(flow.shape[:2]) / (4 * step))))
    a = np.arange(n) * np.pi / n
    u = np.column_stack([np.cos(a), np.sin(a)])
    r = np.full(n, np.nan)
    for m in range(10):
        rm = 0.5 * step * 1.5 ** m
        fast = [np.linalg.norm(flow_at(flow, foe + sg * rm * u), axis=1) >= 2 * MIN_HOP_TRANSLATION
                for sg in (1, -1)]
        r = np.where(np.isnan(r) & fast[0] & fast[1], rm, r)
    return np.vstack([foe + r[:, None] * u, foe - r[:, None] * u])


def _distinct(curves: list[tuple[FlowCurve, np.ndarray, int]], min_sep: float, n_seeds: int = 0) -> list[FlowCurve]:
    """The curves without duplicates: the seeds' curves (start index < n_seeds), then closed
    and long curves first; a curve whose start pixel lies within min_sep px of a kept
    curve's polyline is dropped."""
    order = sorted(range(len(curves)), key=lambda i: (curves[i][2] >= n_seeds, not curves[i][0].closed,
                                                      -len(curves[i][0].pixels)))
    kept: list[FlowCurve] = []
    a = d = np.zeros((0, 2))                       # the kept polylines' segments: starts, vectors
    for i in order:
        curve, p, _ = curves[i]
        t = np.clip(np.einsum("nk,nk->n", p - a, d) / np.maximum(np.einsum("nk,nk->n", d, d), 1e-18), 0, 1)
        if len(a) and np.min(np.linalg.norm(a + t[:, None] * d - p, axis=1)) <= min_sep:
            continue
        kept.append(curve)
        a, d = np.vstack([a, curve.pixels[:-1]]), np.vstack([d, np.diff(curve.pixels, axis=0)])
    return kept


def _fitted(curve: FlowCurve, kind: str, form, tol: float) -> FlowCurve:
    try:
        fit = fit_curve(curve.pixels, kind, curve.closed, form=form, tol=tol)
    except SelfCalibrationError:
        fit = None
    return FlowCurve(curve.pixels, curve.motion, curve.hops, curve.closed, curve.hop_count, fit, curve.edited)


def _check_kind(kind: str, name: str) -> None:
    if kind not in MOTION_KINDS:
        raise SelfCalibrationError(f"unknown motion kind {kind!r}; known: {', '.join(MOTION_KINDS)}")
    if not isinstance(name, str) or not name:
        raise SelfCalibrationError("a motion needs a non-empty name")


def _seed_pixels(seeds, shape) -> np.ndarray:
    """Extra start pixels (M, 2) inside the image; SelfCalibrationError unless finite (M, 2)."""
    if seeds is None:
        return np.zeros((0, 2))
    s = np.asarray(seeds, float).reshape(-1, 2) if np.size(seeds) else np.zeros((0, 2))
    if not np.isfinite(s).all():
        raise SelfCalibrationError("seed pixels must be finite (u, v) pairs")
    h, w = shape
    return s[(s >= -0.5).all(axis=1) & (s[:, 0] <= w - 0.5) & (s[:, 1] <= h - 0.5)]


def _build(flows: list[StepFlow], shape, kind: str, name: str, seeds: np.ndarray, step: float,
           max_hops: int, form, fit_tol: float, rep: Reporter) -> MotionFlow:
    """The MotionFlow of one motion from its checked step flows (module docstring); chains
    also start at the seed pixels (M, 2), whose curves are kept first."""
    rot = kind == "rotation"
    h, w = shape
    fwd_f, bwd_f = [f.forward for f in flows], [f.backward for f in flows]
    centre = flow_fixed_point(np.where(flows[0].measured[..., None], fwd_f[0], np.nan),
                              expanding=None if rot else True)
    pairs = 0
    if not rot and centre is not None and (-0.5 <= centre[0] <= w - 0.5 and -0.5 <= centre[1] <= h - 0.5):
        foe = foe_starts(centre, fwd_f[0], step)         # whole lines through the FOE, not half-lines
        seeds, pairs = np.vstack([foe, seeds]), len(foe) // 2
    starts = np.vstack([seeds, grid_pixels(shape, step, np.isfinite(fwd_f[0]).all(axis=2))])
    min_hop = MIN_HOP if rot else MIN_HOP_TRANSLATION
    fwd = hop_chains(starts, fwd_f, max_hops, close=rot, fuse=rot, min_hop=min_hop)
    open_ = [i for i, c in enumerate(fwd) if c.hop_count is None and i >= 2 * pairs]
    bwd = dict(zip(open_, hop_chains(starts[open_], bwd_f, max_hops, close=rot, fuse=rot, min_hop=min_hop)))
    curves = _distinct(_assemble(name, fwd, bwd, pairs), step / 4, len(seeds))
    if not rot and len(fwd_f) > 1:
        curves = [FlowCurve(_densify(c.pixels, fwd_f), name, hops=False) for c in curves]
    if not curves:
        raise SelfCalibrationError("no flow curves: the flow is unknown almost everywhere (no texture?)")
    rep.step("hop chains")
    if centre is None:
        centre = rotation_centre(curves) if rot else translation_centre(curves, (w, h))
    if centre is not None and not (-0.5 <= centre[0] <= w - 0.5 and -0.5 <= centre[1] <= h - 0.5):
        centre = None
    curves = [_fitted(c, kind, form, fit_tol) for c in curves]
    rep.step("curve fits")
    theta = theta_from_hop_counts([c.hop_count for c in fwd]) if rot else None
    return MotionFlow(name, kind, tuple(curves), centre, theta, tracing=None if rot else flows[-1])


def motion_flow(images, kind: str, name: str, *, seeds=None, step: float = 24.0, fb_tol: float = 0.5,
                max_fused: int = 4, fill_px: float | None = None, max_hops: int = 2000, form: str | None = None,
                fit_tol: float = 0.5, progress=None, cancel=None) -> MotionFlow:
    """The flow curves of one motion from its frames (module docstring).

    kind: "rotation" or "translation"; name: the motion's name (each curve's ``motion``).
    seeds: extra start pixels (M, 2) px, e.g. another rotation's centre pixel (the
    metric solver wants a rotation-2 curve through p₁); their curves are kept first.
    step: pitch, px, of the start pixels' grid. fb_tol: forward–backward tolerance, px.
    max_fused: k-step flows used (pairs (0, 1) … (0, max_fused)). fill_px: flow gaps
    bridged (:func:`fill_gaps`; default 16 px for rotations, whose flow is smooth, 0 for
    translations, whose flow jumps at depth edges). form: force one fitted
    form (else the rule of :mod:`.flow_fit`, with its ``tol`` = fit_tol px).
    progress(done, total, message) and cancel as in :mod:`core.jobs`.
    """
    _check_kind(kind, name)
    frames = check_images(images)
    seeds = _seed_pixels(seeds, frames[0].shape)
    rep = Reporter(progress, cancel, total=min(len(frames) - 1, max(int(max_fused), 1)) + 2)
    flows = _step_flows_of(frames, kind, fb_tol, max_fused, fill_px, rep)
    return _build(flows, frames[0].shape, kind, name, seeds, step, max_hops, form, fit_tol, rep)


def _step_flows_of(frames, kind, fb_tol, max_fused, fill_px, rep) -> list[StepFlow]:
    fill = (16.0 if kind == "rotation" else 0.0) if fill_px is None else fill_px
    return step_flows(frames, fb_tol, max_fused, fill, rep)


def motion_flows(sequences, *, step: float = 24.0, fb_tol: float = 0.5, max_fused: int = 4,
                 fill_px: float | None = None, max_hops: int = 2000, form: str | None = None,
                 fit_tol: float = 0.5, progress=None, cancel=None) -> list[MotionFlow]:
    """The flow curves of several motions: sequences [(images, kind, name)], options as
    :func:`motion_flow`'s. Each rotation's chains also start at the other rotations'
    centre pixels (so a rotation-2 curve passes through p₁ and a rotation-1 one through
    p₂): the dense flows are computed once, the rotations' curves twice."""
    seqs = [(check_images(images), kind, name) for images, kind, name in sequences]
    for _, kind, name in seqs:
        _check_kind(kind, name)
    rep = Reporter(progress, cancel, total=sum(min(len(f) - 1, max(int(max_fused), 1)) + 2 + 2 * (k == "rotation")
                                               for f, k, _ in seqs))
    flows = [_step_flows_of(f, k, fb_tol, max_fused, fill_px, rep) for f, k, _ in seqs]
    opts = {"step": step, "max_hops": max_hops, "form": form, "fit_tol": fit_tol, "rep": rep}
    out = [_build(fl, f[0].shape, k, n, np.zeros((0, 2)), **opts) for fl, (f, k, n) in zip(flows, seqs)]
    centres = [m.centre if m.kind == "rotation" else None for m in out]
    for i, ((f, k, n), fl) in enumerate(zip(seqs, flows)):
        others = [c for j, c in enumerate(centres) if j != i and c is not None]
        if k == "rotation" and others:
            out[i] = _build(fl, f[0].shape, k, n, _seed_pixels(others, f[0].shape), **opts)
    return out
