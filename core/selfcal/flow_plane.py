"""Rotation 1's flow curves on the plane π₁ (docs/algorithms.md §8, metric algorithm,
steps 1–3): concentric circles, their radii and offset angles from translational chords,
and the π₁ position of any point on them.

π₁ is the plane z = h orthogonal to axis 1 (the ray of the centre pixel p₁, +z); its
coordinates are in units of the reference circle's radius (r_ref = 1), so that h is
found later (step 4). The point of rotation-1 chain i at hop parameter k is
r_i (cos φ, sin φ) with φ = φ_i + σ k Θ₁; σ = ±1 makes the frame x, y, z follow the image
axes u, v and the viewing direction around p₁ (right-handed, as the camera frame).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from ..geometry import unit
from .errors import SelfCalibrationError
from .flow_crossings import CurveSpline, crossings

# chords closer than this to a diameter (rad) fix no radius ratio; shorter ones are tangent
_CHORD_MAX, _CHORD_MIN = np.pi - 0.05, 0.02
#: rounds of rejecting outlying chords (beyond 4 robust σ) and solving again
_ROUNDS = 4


def wrap(a):
    """Angles folded into (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a, float), 2 * np.pi)


@dataclass(frozen=True)
class Circles:
    """Rotation 1's hop chains as circles on π₁.

    splines: one per chain; theta: Θ₁ rad per hop; sense: σ; radius (n,), offset (n,):
    r_i and φ_i (NaN for chains no chord reaches); chord_rms: residuals of the radius
    (log r) and offset (rad) systems.
    """

    splines: tuple[CurveSpline, ...]
    theta: float
    sense: float
    radius: np.ndarray
    offset: np.ndarray
    chord_rms: tuple[float, float]

    def angle(self, i: int, k) -> np.ndarray:
        """φ (rad) on chain i at hop parameter(s) k."""
        return self.offset[i] + self.sense * np.asarray(k, float) * self.theta

    def point(self, i: int, k) -> np.ndarray:
        """(m, 2) π₁ points of chain i at hop parameters k (m,)."""
        phi = self.angle(i, k)
        return self.radius[i] * np.column_stack([np.cos(phi), np.sin(phi)])

    @property
    def known(self) -> np.ndarray:
        """Indices of the chains with a radius and an offset."""
        return np.flatnonzero(np.isfinite(self.radius))


def image_sense(pixels: np.ndarray) -> float:
    """σ = +1 when a closed hop chain (n, 2) turns counter-clockwise in (u, v) (positive
    shoelace area: the polar angle about its centre increases along the hops), else −1."""
    u, v = pixels[:, 0] - pixels[:, 0].mean(), pixels[:, 1] - pixels[:, 1].mean()
    return 1.0 if np.sum(u * np.roll(v, -1) - np.roll(u, -1) * v) > 0 else -1.0


def chords(circles: list[CurveSpline], lines: list[CurveSpline], theta: float,
           sense: float) -> np.ndarray:
    """(m, 4) rows (circle i, line l, chord angle, local mid angle) for every translational
    curve that crosses a rotation-1 chain exactly twice (local angles: φ − φ_i)."""
    rows = []
    for i, c in enumerate(circles):
        for j, ln in enumerate(lines):
            st = crossings(c, ln)
            if len(st) != 2:
                continue
            a, b = sense * theta * st[:, 0]
            half = wrap(b - a) / 2
            if _CHORD_MIN < 2 * abs(half) < _CHORD_MAX:
                rows.append((i, j, 2 * abs(half), a + half))
    return np.array(rows, float).reshape(-1, 4)


def _component(rows: np.ndarray, n_c: int, n_l: int) -> tuple[np.ndarray, int]:
    """(mask of chord rows in the largest connected circle–line component, its
    reference circle: the one with most chords)."""
    i, j = rows[:, 0].astype(int), rows[:, 1].astype(int)
    g = coo_matrix((np.ones(len(rows)), (i, n_c + j)), shape=(n_c + n_l,) * 2)
    _, lab = connected_components(g, directed=False)
    counts = np.bincount(lab[:n_c][np.unique(i)], minlength=lab.max() + 1)
    best = int(np.argmax(counts))
    keep = lab[i] == best
    ref = int(np.argmax(np.bincount(i[keep], minlength=n_c)))
    return keep, ref


def _radii(rows: np.ndarray, n_c: int, n_l: int, ref: int) -> tuple[np.ndarray, np.ndarray]:
    """log r_i − log δ_l = −log cos(chord/2), log r_ref = 0: (radii (n_c,), NaN if
    unreached; weighted residual per row)."""
    i, j, ch = rows[:, 0].astype(int), rows[:, 1].astype(int), rows[:, 2]
    w = 1.0 / (np.tan(ch / 2) + 0.1)
    A = np.zeros((len(rows) + 1, n_c + n_l))
    A[np.arange(len(rows)), i] = w
    A[np.arange(len(rows)), n_c + j] = -w
    A[-1, ref] = 1.0
    b = np.append(-np.log(np.cos(ch / 2)) * w, 0.0)
    x = np.linalg.lstsq(A, b, rcond=None)[0]
    res = (A @ x - b)[:-1]
    r = np.full(n_c, np.nan)
    seen = np.unique(i)
    r[seen] = np.exp(x[seen])
    return r, res


def _offsets(rows: np.ndarray, n_c: int, n_l: int, ref: int) -> tuple[np.ndarray, np.ndarray]:
    """ν_l − φ_i = mid_il (mod 2π), φ_ref = 0: (offsets (n_c,), NaN if unreached;
    residual per row, rad). Breadth-first start, then linear least squares on unwrapped
    residuals."""
    i, j, mid = rows[:, 0].astype(int), n_c + rows[:, 1].astype(int), rows[:, 3]
    g = coo_matrix((np.arange(1, len(rows) + 1), (i, j)), shape=(n_c + n_l,) * 2).tocsr()
    order, pred = breadth_first_order(g + g.T, ref, directed=False)
    x = np.full(n_c + n_l, np.nan)
    x[ref] = 0.0
    edge = {(a, b): m for a, b, m in zip(i, j, mid)}
    for node in order[1:]:
        p = pred[node]
        x[node] = x[p] + edge[(p, node)] if node >= n_c else x[p] - edge[(node, p)]
    A = np.zeros((len(rows) + 1, n_c + n_l))
    A[np.arange(len(rows)), j], A[np.arange(len(rows)), i] = 1.0, -1.0
    A[-1, ref] = 1.0
    b = np.append(mid + 2 * np.pi * np.round((x[j] - x[i] - mid) / (2 * np.pi)), 0.0)
    sol = np.linalg.lstsq(A, b, rcond=None)[0]
    off = np.full(n_c, np.nan)
    off[np.unique(i)] = sol[np.unique(i)]
    return off, (A @ sol - b)[:-1]


def fit_circles(circles: list[CurveSpline], lines: list[CurveSpline], theta: float,
                sense: float) -> Circles:
    """Steps 1–2: radii and offset angles of rotation-1 chains from the chords that the
    translational curves cut on them, chords with outlying residuals rejected
    (SelfCalibrationError when fewer than 2 chains are reached)."""
    rows = chords(circles, lines, theta, sense)
    if len(rows) == 0:
        raise SelfCalibrationError("no translational flow curve cuts a rotation-1 flow curve twice")
    for _ in range(_ROUNDS):
        keep, ref = _component(rows, len(circles), len(lines))
        rows = rows[keep]
        r, r_res = _radii(rows, len(circles), len(lines), ref)
        off, o_res = _offsets(rows, len(circles), len(lines), ref)
        bad = _outlying(r_res) | _outlying(o_res)
        if not bad.any():
            break
        rows = rows[~bad]
    if np.isfinite(r).sum() < 2:
        raise SelfCalibrationError("translational chords reach fewer than 2 rotation-1 flow curves")
    rms = (float(np.sqrt(np.mean(r_res ** 2))), float(np.sqrt(np.mean(o_res ** 2))))
    return Circles(tuple(circles), theta, sense, r, off, rms)


def _outlying(res: np.ndarray) -> np.ndarray:
    """Residuals beyond 4 robust σ (1.4826 MAD; never below 1e-9). The MAD is over the
    nonzero residuals: a chord that alone links its circle or line (a bridge of the
    chord graph) has residual 0 whatever its error, and many such would make σ ≈ 0 and
    reject every chord of a loop, splitting the circles apart."""
    a = np.abs(res)
    loop = a > 1e-12 * max(float(a.max(initial=0.0)), 1e-300)
    return a > 4 * max(1.4826 * float(np.median(a[loop])) if loop.any() else 0.0, 1e-9)


def locate(circ: Circles, pixel, p1) -> np.ndarray:
    """(2,) π₁ position of an image point between two rotation-1 circles (or between p₁,
    the origin, and the innermost one): the π₁ points of its nearest points on the circle
    just around it and the one just inside, interpolated linearly in the signed pixel
    distance (exact on a circle)."""
    cands = [(float(np.linalg.norm(np.asarray(pixel, float) - p1)), np.zeros(2))]
    for i in circ.known:
        sp = circ.splines[i]
        k, dist = sp.nearest(pixel)
        if sp.period is None and not (sp.lo < k < sp.hi):
            continue
        cands.append((-circ.sense * dist, circ.point(i, [k])[0]))    # > 0: outside circle i
    around = [c for c in cands if c[0] <= 0]
    if not around:
        raise SelfCalibrationError("the centre pixel of rotation 2 is not inside a rotation-1 "
                                   "flow curve with a known radius")
    (ra, pa), (rb, pb) = max(around, key=lambda c: c[0]), min((c for c in cands if c[0] >= 0),
                                                              key=lambda c: c[0])
    w = 0.0 if rb == ra else -ra / (rb - ra)
    return pa + w * (pb - pa)


def on_circles(circ: Circles, sp: CurveSpline) -> tuple[np.ndarray, np.ndarray]:
    """Crossings of a curve with the known rotation-1 circles: (its parameters (m,),
    π₁ points (m, 2))."""
    ts, pts = [], []
    for i in circ.known:
        st = crossings(circ.splines[i], sp)
        if len(st):
            ts.append(st[:, 1])
            pts.append(circ.point(i, st[:, 0]))
    if not ts:
        return np.zeros(0), np.zeros((0, 2))
    return np.concatenate(ts), np.concatenate(pts)


def rays(points: np.ndarray, h: float) -> np.ndarray:
    """Unit rays (m, 3) towards π₁ points (m, 2) at height h."""
    return unit(np.column_stack([points, np.full(len(points), h)]))
