"""Sub-pixel chessboard corners refined in locally rectified patches, with an uncertainty.

    ref = refine_grid(gray, grid)       # grid (R, C, 2) px, as a finder returns it
    ref.pixels (R*C, 2) px, ref.sigma_px (R*C,) px, ref.unstable (R*C,) bool

Each corner is refined in the frame of the board around it: a local map ``M`` from
board-local coordinates (the corner at (0, 0), its grid neighbours at integer
offsets, 1 = one square) to image pixels — a homography plus quadratic terms in its
numerator (:func:`local_maps`) — is fitted to the corner and its neighbours up to
:data:`NB` steps away, so the local perspective and the lens distortion up to second
order are undone and the square edges through the corner are straight in the patch.
(A plain homography leaves a distorted edge curved, and the corner of a patch with
curved edges is biased along the curvature: on fisheye renders with 25-40 px squares,
+0.1 px outwards, on a real fisheye with 60 px squares +0.25 px, growing to the rim.)
The patch (``S`` samples per square, S ≈ the image's square size in px, a window of
:data:`HALF` squares either side) is resampled from the image through ``M``, and the
corner ``q`` is the centre about which the patch is most nearly symmetric under a half
turn — an X-junction blurred by any point-symmetric blur is, whatever its angles and
contrast: ``q`` minimises ``Σ w (I(q + p) − I(q − p))²`` over patch offsets ``p``, with a
Gaussian weight ``w`` — solved by Gauss-Newton steps from the current estimate,
resampling each time (a trust region of half the window per step; from the second step
on, each corner's step is scaled by what the ratio of its last two steps shows: the
central differences of a sharp resampled edge underestimate its slope, so plain steps
overshoot and alternate, which the scaling removes without moving the solution). ``q`` maps back to
the image through ``M``. The maps are fitted once, to the finder's corners: refitting
them to the refined corners and solving again changed the real sets' RMS by < 0.002 px
and cost 40 % of the time.
(``cornerSubPix``'s gradient-orthogonality condition, solved in the same patches, was
worse on every real set tried: Raycal's fisheye model's in-sample RMS on
ocamcalib_mei_catadioptric 0.401 px with it, 0.320 px with this, 0.379 px on SB's
corners; it weighs only the gradients' directions, so weak structure far in the window
pulls the corner, and it needed windows smaller than the renders' noise allows.)

Uncertainty: the image noise σₙ (:func:`image_noise`) propagated through that fit:
with ``D(p) = I(q + p) − I(q − p)`` and ``G(p) = ∇I(q + p) − ∇I(q − p)``, the step is
``−A⁻¹ Σ w G D`` with ``A = Σ w G Gᵀ``; each pair ``p, −p`` enters twice and ``D`` has
twice the pixel variance, so ``cov(q) = 4 σₙ² A⁻¹ (Σ w² G Gᵀ) A⁻¹`` (patch px), mapped to
image pixels by the Jacobian of ``M``; ``sigma_px`` is its RMS per axis, with
:data:`SIGMA_FLOOR` added in quadrature. Low contrast, blur and noise raise it.

Runaways. A corner *runs away* when its solve ends more than :data:`MAX_MOVE` of a
square from its start, or from its neighbours' leave-one-out prediction (its map
fitted without it and without the other runaways, evaluated at its board position: a
finder's corner a square off on a compressed rim converges where it started, and only
its neighbours show it). The square is measured on the finder's grid (the shorter unit
step of the map fitted to the starting points), not on the refined one. A runaway is
restarted from its neighbours' prediction and judged from there; the check is repeated
after each of the :data:`RESTARTS` rounds (a corner whose neighbours were wrong at the
first check is caught once they are fixed). The check is screened by a cheaper
leave-one-out prediction, the quadratic polynomial in board offsets fitted to the same
neighbours (:func:`_loo_predictor`, one product with a cached matrix): where no corner
ran from its start and every corner is within half the limit of that prediction, the
maps' check is skipped (a runaway is about a square, 2.5 limits, off; on the real sets
the two predictions differ by up to 0.66 of the limit, the polynomial's from the
refined corners by up to 0.75). Rule for ``unstable``: the solve did not
converge; or the corner still runs away after the restarts (it is then placed at its
neighbours' prediction); or it ran away from a start its neighbours agreed with
(within the same limit: its own patch pulled it — another saddle or an edge within
reach — so its restarted solution is kept but not trusted); or the patch is an edge
rather than a corner (``A``'s eigenvalue ratio below :data:`MIN_ISOTROPY`). A runaway
from a start its neighbours did not agree with was the finder's error: its restart,
converged near the prediction, is a good corner. Flagged corners are left out of the
fits and shown in Review.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

INNER = 10           # Gauss-Newton steps at most (a corner stops at a step < STOP)
STOP = 0.035        # patch px: the scaled steps' ratio is ≈ 0.1-0.2, so the step left is ≤ 0.007
STEP_TOL = 0.05      # patch px: a corner whose last step is larger has not converged
HALF = 0.45          # half-window, in squares (neighbour corners are 1 square away)
MAX_MOVE = 0.4       # squares: a corner moving farther is unstable
MIN_ISOTROPY = 0.05  # min/max eigenvalue of the fit's A = Σ w G Gᵀ below this: an edge
WEIGHT_SIGMA = 0.7   # Gaussian pixel weight: sigma as a fraction of the half-window
SIGMA_FLOOR = 0.03   # px, added in quadrature: above the error per axis on noise-free renders (≤ 0.025)
S_RANGE = (12, 40)   # samples per square (patch px per square), from the image's scale
NB = 2               # neighbourhood half-size (grid steps) of the local map fits
INVERT_ITERS = 1     # Newton steps inverting a map (a start for the solve: error ~1e-4 sq)
RESTARTS = 2         # further passes over the runaways only, each from its neighbours' prediction
# squares of the largest grid step around the corners that the patches are sampled from: a
# solve moves a corner by at most INNER trust-region steps of HALF / 2 (2.25 squares) and
# samples HALF·√2 (0.64) around it, so within 3 squares of its start; 4 allows the
# squares beyond the board to be a third larger than the largest on it
ROI_MARGIN = 4.0


@dataclass(frozen=True)
class Refined:
    """Refined corners of one grid, row-major like the input grid.

    pixels: (N, 2) px; sigma_px: (N,) px, RMS per axis of the corner's standard error;
    unstable: (N,) bool (see the module docstring); moved_px: (N,) px from the input.
    """

    pixels: np.ndarray
    sigma_px: np.ndarray
    unstable: np.ndarray
    moved_px: np.ndarray


@lru_cache(maxsize=16)
def _neighbour_offsets(rows: int, cols: int):
    """For each corner: (N, K) indices of its (2·NB+1)² grid neighbours (−1 where off the
    grid) and (K, 2) their board offsets (dx = column step, dy = row step); cached, not
    to be modified."""
    dy, dx = np.mgrid[-NB:NB + 1, -NB:NB + 1]
    off = np.stack([dx.ravel(), dy.ravel()], 1).astype(float)
    r, c = np.mgrid[0:rows, 0:cols]
    rr = r.ravel()[:, None] + dy.ravel()[None, :]
    cc = c.ravel()[:, None] + dx.ravel()[None, :]
    ok = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
    return np.where(ok, rr * cols + cc, -1), off


def _monomials(x, y):
    """(..., 6) terms x, y, 1, x², x y, y² of board-local coordinates (the map's basis)."""
    m = np.empty(np.shape(x) + (6,))
    m[..., 0], m[..., 1], m[..., 2] = x, y, 1.0
    m[..., 3], m[..., 4], m[..., 5] = x * x, x * y, y * y
    return m


@lru_cache(maxsize=16)
def _monomial_products(rows: int, cols: int) -> np.ndarray:
    """(K, 36) products m mᵀ of the monomials of the K neighbour offsets (flattened);
    cached, not to be modified."""
    off = _neighbour_offsets(rows, cols)[1]
    m = _monomials(off[:, 0], off[:, 1])
    return (m[:, :, None] * m[:, None, :]).reshape(len(off), 36)


@lru_cache(maxsize=16)
def _fit_pattern(rows: int, cols: int, own: bool):
    """The neighbourhoods of :func:`local_maps` without skipped corners: (N, K) indices
    (0 where off the grid or, with own=False, the corner itself), (N, K) weights 1/0, and
    (N, nq, nq) the inverses of the numerators' normal matrices Σ m mᵀ (they depend only
    on which neighbours there are; None where one is singular); cached, read-only."""
    nb, off = _neighbour_offsets(rows, cols)
    valid = nb >= 0
    if not own:
        valid[:, len(off) // 2] = False                             # offset (0, 0)
    w = valid.astype(float)
    nq = 6 if min(rows, cols) >= 3 else 3
    Sw = (w @ _monomial_products(rows, cols)).reshape(-1, 6, 6)[:, :nq, :nq]
    try:
        Sw_inv = np.linalg.inv(Sw)
        Sw_inv.setflags(write=False)
    except np.linalg.LinAlgError:
        Sw_inv = None
    idx = np.where(valid, nb, 0)
    idx.setflags(write=False)
    w.setflags(write=False)
    return idx, w, Sw_inv


@lru_cache(maxsize=16)
def _loo_predictor(rows: int, cols: int):
    """(N, N) matrix P: ``P @ px`` (px (N, 2) row-major) is each corner's prediction by
    the polynomial of :func:`local_maps`' numerators (quadratic; affine for fewer than 3
    rows or columns) in board offsets, fitted by least squares to its neighbours within
    :data:`NB` steps, itself left out: the leave-one-out maps without their perspective
    denominator, one matrix product for all corners. None where a fit is singular;
    cached, read-only."""
    idx, w, Sw_inv = _fit_pattern(rows, cols, False)
    if Sw_inv is None:
        return None
    nq = Sw_inv.shape[1]
    off = _neighbour_offsets(rows, cols)[1]
    m = _monomials(off[:, 0], off[:, 1])[:, :nq]                    # (K, nq)
    wk = w * (Sw_inv[:, 2, :] @ m.T)                                # (N, K): the fit's value at 0
    P = np.zeros((len(idx), len(idx)))
    np.add.at(P, (np.arange(len(idx))[:, None].repeat(idx.shape[1], 1), idx), wk)
    P.setflags(write=False)
    return P


def local_maps(px: np.ndarray, rows: int, cols: int, skip=None, own: bool = True) -> np.ndarray:
    """(N, 3, 6) local maps board-local coordinates → image px, one per corner.

    A map is ``(u, v) = (M₀·m, M₁·m) / M₂·m`` over the monomials m = (x, y, 1, x², xy, y²)
    (:func:`_monomials`; the denominator has no quadratic terms): a homography (the
    first three columns) plus quadratic terms in the numerator, so the curvature that a
    lens's distortion gives the square edges through a corner is undone to second order
    (a homography maps lines to lines: it leaves a curved edge curved, and the corner
    of a patch with curved edges is biased along the curvature — outwards on a
    fisheye, growing with the square size). Fitted by linear
    least squares (the DLT form, M₂·(0, 0, 1) = 1) to the corner's neighbours within
    :data:`NB` grid steps (at least 3 × 3 points, enough for the 14 unknowns); a grid
    with fewer than 3 rows or columns gets plain homographies.

    px: (R*C, 2) corners, row-major; skip: (R*C,) bool, corners left out of every fit
    (a skipped corner's own map is then its neighbours' prediction of it); own=False
    leaves every corner out of its own map's fit (a leave-one-out prediction). The fit is
    done in coordinates centred on the corner and scaled by the local spacing for
    conditioning."""
    n = len(px)
    nq = 6 if min(rows, cols) >= 3 else 3                          # numerator terms
    idx, w, Sw_inv = _fit_pattern(rows, cols, own)
    if skip is not None and np.any(skip):
        valid = (w > 0) & ~np.asarray(skip, bool)[idx]
        idx, w, Sw_inv = np.where(valid, idx, 0), valid.astype(float), None
    p = np.take(px, idx, axis=0) - px[:, None, :]                    # (N, K, 2)
    r2 = np.einsum("nki,nki->nk", p, p)                              # (N, K) |p|²
    inv = 1.0 / np.sqrt(np.einsum("nk,nk->n", w, r2) / np.maximum(w.sum(1) - 1, 1))
    scale = 1.0 / inv                                                # (N,) ≈ spacing
    # normal equations of the DLT rows (m, 0, −u m_xy, −u), (0, m, −v m_xy, −v) summed
    # over the valid neighbours: every block is a weighted sum of the products m mᵀ
    # (the monomials are the same for every corner), one matrix product for all;
    # (u, v) = p / scale
    wts = np.empty((n, 4, idx.shape[1]))                             # (N, 4, K)
    wts[:, 0] = w
    np.multiply(w[..., None] * inv[:, None, None], p, out=wts[:, 1:3].transpose(0, 2, 1))
    np.multiply(w * r2, (inv * inv)[:, None], out=wts[:, 3])
    S = (wts.reshape(4 * n, -1) @ _monomial_products(rows, cols)).reshape(n, 4, 6, 6)
    # unknowns: the numerators a, b (nq each) and the denominator's x, y terms d (its
    # constant is 1: the corner maps to the origin of the centred coordinates, not 0).
    # The equations Sw a = Su d + su, Sw b = Sv d + sv (one matrix Sw for both) and
    # Sr d − Suᵀ a − Svᵀ b = −sr are solved by eliminating a and b (the Schur complement:
    # one nq × nq solve with 6 right-hand sides, then 2 × 2)
    rhs = np.concatenate([S[:, 1, :nq, :3], S[:, 2, :nq, :3]], 2)   # Su d-cols, su; Sv …
    if Sw_inv is not None:
        X = Sw_inv @ rhs                                             # (N, nq, 6)
    else:
        try:
            X = np.linalg.solve(S[:, 0, :nq, :nq], rhs)
        except np.linalg.LinAlgError:   # too few neighbours left
            X = np.linalg.pinv(S[:, 0, :nq, :nq]) @ rhs
    Su, Sv = S[:, 1, :nq, :2], S[:, 2, :nq, :2]
    T = Su.transpose(0, 2, 1) @ X[..., :3] + Sv.transpose(0, 2, 1) @ X[..., 3:]   # (N, 2, 3)
    C = S[:, 3, :2, :2] - T[..., :2]
    r = -S[:, 3, :2, 2] + T[..., 2]
    det = C[:, 0, 0] * C[:, 1, 1] - C[:, 0, 1] * C[:, 1, 0]
    det = np.where(det != 0, det, np.inf)           # a singular system: no perspective term
    d = np.stack([C[:, 1, 1] * r[:, 0] - C[:, 0, 1] * r[:, 1],
                  C[:, 0, 0] * r[:, 1] - C[:, 1, 0] * r[:, 0]], 1) / det[:, None]
    Mn = np.zeros((n, 3, 6))
    Mn[:, 0, :nq] = (X[..., :2] @ d[..., None])[..., 0] + X[..., 2]
    Mn[:, 1, :nq] = (X[..., 3:5] @ d[..., None])[..., 0] + X[..., 5]
    Mn[:, 2, :2], Mn[:, 2, 2] = d, 1.0
    # back to image px: (u, v) = corner + scale · (u', v')
    M = np.empty_like(Mn)
    M[:, :2] = scale[:, None, None] * Mn[:, :2] + px[:, :, None] * Mn[:, 2:3]
    M[:, 2] = Mn[:, 2]
    return M


def _map_and_jacobian(M: np.ndarray, xy: np.ndarray):
    """The maps M (N, 3, 6) at board-local xy (N, 2): image px (N, 2) and the
    Jacobian (N, 2, 2) d(image px)/d(board-local)."""
    x, y = xy[:, 0, None], xy[:, 1, None]
    h = (M @ _monomials(xy[:, 0], xy[:, 1])[..., None])[..., 0]             # (N, 3)
    dh = np.empty((len(M), 3, 2))                                          # dh / d(x, y)
    dh[..., 0] = M[..., 0] + 2 * x * M[..., 3] + y * M[..., 4]
    dh[..., 1] = M[..., 1] + x * M[..., 4] + 2 * y * M[..., 5]
    uv = h[:, :2] / h[:, 2:]
    return uv, (dh[:, :2] - uv[..., None] * dh[:, 2:3]) / h[:, 2, None, None]


def _at_origin(M: np.ndarray):
    """The maps M (N, 3, 6) at the board-local origin (each map's corner): image px (N, 2)
    and the Jacobian (N, 2, 2) (:func:`_map_and_jacobian` at 0, in closed form)."""
    w = M[:, 2, 2, None]
    xy = M[:, :2, 2] / w
    return xy, (M[:, :2, :2] - xy[..., None] * M[:, 2, None, :2]) / w[..., None]


def _invert(M: np.ndarray, px: np.ndarray) -> np.ndarray:
    """(N, 2) board-local points that the maps M (N, 3, 6) take to px (N, 2): Newton's
    method from the corner (the origin); the maps are near-affine over a square."""
    c = np.zeros((len(M), 2))
    for it in range(INVERT_ITERS):
        if it:
            r, J = _map_and_jacobian(M, c)
            r = r - px
        else:
            r, J = _at_origin(M)
            r = r - px
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        if np.any(det == 0):     # a degenerate map (coincident corners): as LAPACK would
            raise np.linalg.LinAlgError("Singular matrix")
        c[:, 0] -= (J[:, 1, 1] * r[:, 0] - J[:, 0, 1] * r[:, 1]) / det
        c[:, 1] -= (J[:, 0, 0] * r[:, 1] - J[:, 1, 0] * r[:, 0]) / det
    return c


def _spacing(M: np.ndarray) -> np.ndarray:
    """(N,) px per square at each map's corner: the shorter of M's two unit steps."""
    J = _at_origin(M)[1]
    return np.sqrt(np.minimum(J[:, 0, 0] ** 2 + J[:, 1, 0] ** 2, J[:, 0, 1] ** 2 + J[:, 1, 1] ** 2))


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) distances between the points a and b (N, 2)."""
    d = a - b
    return np.hypot(d[:, 0], d[:, 1])


def _grid_steps(px: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """(K,) px distances between the row and column neighbours of the grid px (R*C, 2)."""
    g = px.reshape(rows, cols, 2)
    dx, dy = g[:, 1:] - g[:, :-1], g[1:] - g[:-1]
    return np.concatenate([np.hypot(dx[..., 0], dx[..., 1]).ravel(),
                           np.hypot(dy[..., 0], dy[..., 1]).ravel()])


def _scale(d: np.ndarray) -> int:
    """Samples per square: the median of the grid steps d (:func:`_grid_steps`), clipped."""
    m = len(d) // 2
    part = np.partition(d, [m - 1, m])
    median = part[m] if len(d) % 2 else 0.5 * (part[m - 1] + part[m])
    return int(np.clip(median, *S_RANGE))


def _roi(gray: np.ndarray, px: np.ndarray, step: float):
    """The part of ``gray`` (H, W) every patch sample can reach, as float32 (the image
    remap samples), and its top-left pixel (x0, y0): the corners px (N, 2) and
    :data:`ROI_MARGIN` squares of ``step`` px around them, within the image."""
    h, w = gray.shape
    m = ROI_MARGIN * step + 2.0
    x0, y0 = np.clip(np.floor(px.min(0) - m), 0, (w - 1, h - 1)).astype(int)
    x1, y1 = np.clip(np.ceil(px.max(0) + m) + 1, (x0 + 1, y0 + 1), (w, h)).astype(int)
    out = _scratch("roi", (y1 - y0, x1 - x0), np.float32)
    np.copyto(out, gray[y0:y1, x0:x1])
    return out, np.array([x0, y0])


_SCRATCH = threading.local()


def _scratch(name: str, shape: tuple[int, int], dtype) -> np.ndarray:
    """This thread's reusable C-contiguous array ``shape`` of ``dtype`` for the temporary
    ``name`` (valid until the next call with that name in this thread): an image-sized
    temporary allocated afresh for every image is mapped from the system each time, and
    its page faults cost several times the work (the float32 board crop of a 1032 × 778
    image: about 1.1 ms, against 0.07 ms for the conversion into reused memory)."""
    n = int(shape[0]) * int(shape[1])
    buf = getattr(_SCRATCH, name, None)
    if buf is None or buf.dtype != dtype or buf.size < n:
        buf = np.empty(n, dtype)
        setattr(_SCRATCH, name, buf)
    return buf[:n].reshape(shape)


def _shifted(M: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """The maps M (N, 3, 6) with image px measured from ``origin`` (x0, y0)."""
    out = M.copy()
    out[:, :2] -= origin[None, :, None] * M[:, 2:3]
    return out


def _patch_basis(off: np.ndarray, s: float) -> np.ndarray:
    """(P·P, 6) float32 monomials (:func:`_monomials`) of the board-local patch offsets
    off / s, off (P, P, 2) patch px (x varies along columns, y along rows), row-major."""
    return _monomials(off[..., 0].ravel() / s, off[..., 1].ravel() / s).astype(np.float32)


def _patch_map(M: np.ndarray, c: np.ndarray, basis: np.ndarray):
    """Image px (x, y), each (P·P, n) float32 (cv2.remap's maps; sample-major, one column
    per corner), of the samples c + δ through the local maps M (n, 3, 6)
    (:func:`local_maps`), c (n, 2) board-local, δ the patch offsets whose monomials are
    ``basis`` (P·P, 6) (:func:`_patch_basis`).

    Each row of M, a quadratic in (x, y), is re-expanded about c as a quadratic in δ
    (the same second-order terms; first-order and constant terms from M's derivatives
    and value at c), so all samples of all corners are one matrix product."""
    cx, cy = c[:, 0, None], c[:, 1, None]                               # (n, 1)
    Mc = M.copy()
    Mc[..., 0] += 2 * M[..., 3] * cx + M[..., 4] * cy
    Mc[..., 1] += M[..., 4] * cx + 2 * M[..., 5] * cy
    Mc[..., 2] = (M @ _monomials(c[:, 0], c[:, 1])[..., None])[..., 0]
    n = len(M)
    h = basis @ Mc.transpose(2, 1, 0).reshape(6, -1).astype(np.float32)   # (P·P, 3n)
    return cv2.divide(h[:, :n], h[:, 2 * n:]), cv2.divide(h[:, n:2 * n], h[:, 2 * n:])


def _weights(off, k):
    """(2, F) float32 rows 2w, 2w² over the flat sample indices f = m1 + 0 … m1 + F − 1
    of the row-major m1 × m1 patch (m1 = 2k + 3; off (m1, m1, 2) its offsets p): w a
    Gaussian of |p| on the first ⌈P²/2⌉ of the inner P × P pixels (P = 2k + 1; the
    others are their mirror images −p), doubled because each pixel stands for its
    mirror image too; 0 on the border columns and past the centre, whose differences
    are not central. F = k·m1 + k + 2 ends at the centre."""
    m1 = 2 * k + 3
    p = off.reshape(-1, 2)[m1:m1 * (k + 1) + k + 2]
    w = np.exp(-0.5 * (p[:, 0] ** 2 + p[:, 1] ** 2) / (WEIGHT_SIGMA * k) ** 2)
    col = np.arange(m1, m1 + len(p)) % m1
    w[(col == 0) | (col == m1 - 1)] = 0.0
    return (2.0 * np.stack([w, w ** 2])).astype(np.float32)


# the sums of (2 G)(2 G) and (2 G) D: the exact factors back to G G and G D
_HALVES = np.array([0.25, 0.25, 0.25, 0.5, 0.5])[:, None]
# the products formed as Gx·(Gx, Gy, D), Gy·(Gy, D), in the order Gx², Gx Gy, Gy², Gx D, Gy D
_ORDER = np.array([0, 1, 3, 2, 4])


def _symmetry_sums(img, M, c, basis, k, W):
    """Weighted sums over the inner P×P pixels (P = 2k + 1) of the patches through M
    (n, 3, 6) centred on c (n, 2) (basis: :func:`_patch_basis` of the m1 × m1 sample
    offsets, m1 = P + 2; W from :func:`_weights`): (2, 5, n), Σ w · and Σ w² · of the
    rows Gx², Gx Gy, Gy², Gx D, Gy D of the point-symmetry residual D(p) = I(p) − I(−p)
    and its derivative G(p) = ∇I(p) − ∇I(−p) with respect to a shift of the centre
    (central differences). The terms of p and −p are equal (D and G change sign), so
    half the pixels are summed (the first rows, row-major). 2 G is the central
    difference of the symmetric sum I(p) + I(−p), so only those rows are differenced.
    All on the flat sample index f (row-major): −p is the reversed index, the x and y
    neighbours are f ± 1 and f ± m1 (contiguous slices: no copies; a border column's
    wrapped neighbour has weight 0)."""
    n, F = len(M), W.shape[1]
    m1 = 2 * k + 3
    patch = cv2.remap(img, *_patch_map(M, c, basis), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE)               # (m1², n)
    rev = patch[::-1]                                                # I(−p)
    both = patch[:F + 2 * m1] + rev[:F + 2 * m1]                     # I(p) + I(−p)
    v = np.empty((3, F, n), np.float32)                              # 2 Gx, 2 Gy, D
    np.subtract(both[m1 + 1:m1 + F + 1], both[m1 - 1:m1 + F - 1], out=v[0])
    np.subtract(both[2 * m1:], both[:F], out=v[1])
    np.subtract(patch[m1:m1 + F], rev[m1:m1 + F], out=v[2])
    prod = np.empty((5, F, n), np.float32)                           # in the order of _ORDER
    np.multiply(v[0], v, out=prod[:3])
    np.multiply(v[1], v[1:], out=prod[3:])
    return (W @ prod)[_ORDER].transpose(1, 0, 2).astype(float) * _HALVES


def _gram(a11, a12, a22):
    """The determinant of A = [[a11, a12], [a12, a22]] (each (n,)) and whether A is
    invertible (its determinant not negligible)."""
    det = a11 * a22 - a12 * a12
    tr = np.maximum(a11 + a22, 1e-12)
    return det, det > 1e-9 * tr * tr


def _step(A):
    """Gauss-Newton step (n, 2) patch px of the point-symmetry fit from the Σ w sums
    A (5, n) of :func:`_symmetry_sums`: the shift q minimising Σ w (D + G·q)², i.e.
    −A⁻¹ Σ w G D (0 where A is singular)."""
    a11, a12, a22, b1, b2 = A
    det, ok = _gram(a11, a12, a22)
    r = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    q = np.empty((len(det), 2))
    np.multiply(a12 * b2 - a22 * b1, r, out=q[:, 0])
    np.multiply(a12 * b1 - a11 * b2, r, out=q[:, 1])
    return q


def _covariance(S):
    """From the last :func:`_symmetry_sums` S (2, 5, n) of each corner: (cov (n, 2, 2)
    patch px² per unit pixel noise variance, 4 A⁻¹ B A⁻¹ with B = Σ w² G Gᵀ (the pairs
    p, −p give the same term twice and D(p) has twice the pixel variance), A
    invertible (n,), isotropy (n,) = A's eigenvalue ratio (0 where singular))."""
    a11, a12, a22 = S[0, :3]
    det, ok = _gram(a11, a12, a22)
    r = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
    inv = np.empty((len(det), 2, 2))                                  # A⁻¹ (identity if singular)
    inv[:, 0, 0], inv[:, 0, 1], inv[:, 1, 1] = a22 * r, -a12 * r, a11 * r
    inv[~ok] = np.eye(2)
    inv[:, 1, 0] = inv[:, 0, 1]
    B = S[1, [0, 1, 1, 2]].T.reshape(-1, 2, 2)
    mid, rad = 0.5 * (a11 + a22), np.hypot(0.5 * (a11 - a22), a12)    # eigenvalues mid ∓ rad
    iso = np.where(ok, (mid - rad) / np.maximum(mid + rad, 1e-12), 0.0)
    return 4.0 * (inv @ B @ inv), ok, iso


@lru_cache(maxsize=S_RANGE[1] - S_RANGE[0] + 1)
def _patch_setup(s: int):
    """For ``s`` samples per square: the half-window k (patch px), the weights
    (:func:`_weights`) and the monomial basis (:func:`_patch_basis`) of the sampled
    patch, side 2k + 3 (one extra sample each side for the gradients); cached (every
    ``s`` of :data:`S_RANGE`), not to be modified."""
    k = int(np.ceil(HALF * s))
    t = np.arange(-k - 1, k + 2, dtype=np.float64)
    gy, gx = np.meshgrid(t, t, indexing="ij")
    off = np.stack([gx, gy], -1)
    return k, _weights(off, k), _patch_basis(off, s)


def _solve(img: np.ndarray, M: np.ndarray, s: int, c0: np.ndarray):
    """Point-symmetry corner of each patch through M (N, 3, 6): the centre about which
    the patch is most nearly symmetric under a half turn, iterating each corner from
    c0 (N, 2) board-local until its step is below :data:`STOP` (at most
    :data:`INNER` times), in a window of :data:`HALF` squares.

    Returns (c (N, 2) board-local corner, cov (N, 2, 2) in patch px² per unit pixel
    noise variance, converged (N,), isotropy (N,))."""
    n = len(M)
    k, W, basis = _patch_setup(s)
    c, step, S = c0.copy(), np.full(n, np.inf), np.zeros((2, 5, n))
    idx, Ma, ca = np.arange(n), M, c0             # the corners still iterating, their maps, c
    last = gain = None                             # the last raw step, the step scale applied
    for it in range(INNER):
        Sa = _symmetry_sums(img, Ma, ca, basis, k, W)
        q = _step(Sa[0])
        norm = np.hypot(q[:, 0], q[:, 1])
        # a trust region of half the half-window: the linearisation holds within the
        # edges' blur, and a far start must not jump to another saddle
        scale = 0.5 * k / np.maximum(norm, 1e-12)
        if it:
            # the step's length, not its fixed point (q = 0), is off: the central
            # differences of a sharp resampled edge underestimate its slope, so steps
            # overshoot and alternate. From the ratio ρ of this raw step to the last, the
            # scale that would have made the last step exact is gain / (1 − ρ)
            qx, qy, lx, ly = q[:, 0], q[:, 1], last[:, 0], last[:, 1]
            rho = (qx * lx + qy * ly) / np.maximum(lx * lx + ly * ly, 1e-12)
            g = gain / (1.0 - np.minimum(np.maximum(rho, -0.9), 0.5))
            scale = np.minimum(np.minimum(np.maximum(g, 0.3), 1.5), scale)
        else:
            scale = np.minimum(scale, 1.0)
        ca = ca + q * (scale / s)[:, None]
        now = np.minimum(norm, 0.5 * k)
        go = now >= STOP                               # converged (or NaN) corners stop
        if it == INNER - 1:
            go[:] = False
        if not go.all():
            j = idx[~go]
            c[j], S[..., j], step[j] = ca[~go], Sa[..., ~go], now[~go]
            if not go.any():
                break
            idx, Ma, ca, q, scale = idx[go], Ma[go], ca[go], q[go], scale[go]
        last, gain = q, scale
    cov, ok, iso = _covariance(S)
    return c, cov, (step < STEP_TOL) & ok, iso


def image_noise(img: np.ndarray) -> float:
    """Standard deviation of the image noise (grey levels), Immerkær's estimator (the mean
    absolute response to a Laplacian difference mask that cancels smooth structure),
    at least the quantisation noise 1/√12."""
    k = np.array([1, -2, 1], np.float32)        # the mask is k kᵀ: separable
    img = np.asarray(img)
    if img.dtype == np.uint8:   # exact in int16 (|response| ≤ 16·255), 8× faster than float
        out = _scratch("noise", img.shape, np.int16)
        r = cv2.sepFilter2D(img, cv2.CV_16S, k, k, dst=out)[1:-1, 1:-1]
    else:
        r = cv2.sepFilter2D(img.astype(np.float32), -1, k, k)[1:-1, 1:-1]
    mean_abs = cv2.norm(r, cv2.NORM_L1) / r.size
    return max(float(np.sqrt(np.pi / 2) / 6 * mean_abs), 12 ** -0.5)


def refine_grid(gray: np.ndarray, grid: np.ndarray) -> Refined:
    """Refine a detected chessboard grid (R, C, 2) px (R, C ≥ 2) in ``gray`` (H, W).

    See the module docstring for the method, the uncertainty and the unstable rule."""
    rows, cols = grid.shape[:2]
    start = grid.reshape(-1, 2).astype(float)
    d = _grid_steps(start, rows, cols)
    s = _scale(d)
    img, origin = _roi(gray, start, float(d.max()))
    M = local_maps(start, rows, cols)
    limit = MAX_MOVE * _spacing(M)                          # px, from the finder's grid
    c, cov, conv, iso = _solve(img, _shifted(M, origin), s, _invert(M, start))
    px, J = _map_and_jacobian(M, c)
    ref = start.copy()                                       # where a corner is judged from
    ran = ~(_dist(px, start) <= limit)     # a runaway (or NaN)
    ever = ran.copy()
    # the leave-one-out check below, screened first by the cheaper polynomial prediction
    # (:func:`_loo_predictor`): where no corner ran off and every corner is within half the
    # limit of it, the rational maps' prediction (which differs from it by far less on a
    # smooth grid) finds no runaway either, and the check is skipped
    P = _loo_predictor(rows, cols)
    quick = (P is not None and not ran.any()
             and bool(np.all(_dist(px, P @ px) <= 0.5 * limit)))
    for it in range(0 if quick else RESTARTS + 1):
        # each corner's leave-one-out map, fitted without the runaways: a corner far from
        # its neighbours' prediction (its map's origin) ran off too
        loo = local_maps(np.where(ran[:, None], start, px), rows, cols, skip=ran, own=False)
        pred = _at_origin(loo)[0]
        ran |= ~(_dist(px, pred) <= limit)
        ever |= ran
        ref[ran] = pred[ran]
        if it == RESTARTS or not ran.any():
            break
        # each runaway restarts at its neighbours' prediction and is judged from there
        todo = ran.copy()
        c[todo], cov[todo], conv[todo], iso[todo] = _solve(img, _shifted(loo[todo], origin), s,
                                                           np.zeros((todo.sum(), 2)))
        M[todo] = loo[todo]
        px[todo], J[todo] = _map_and_jacobian(loo[todo], c[todo])
        ran[todo] = ~(_dist(px[todo], ref[todo]) <= limit[todo])
    # the trace of J cov Jᵀ (image px² per unit noise variance; J per patch px)
    tr = ((J @ cov) * J).sum((1, 2)) * (image_noise(gray) / s) ** 2
    sigma = np.sqrt(np.maximum(0.5 * tr, 0.0) + SIGMA_FLOOR ** 2)
    # a runaway from a start its neighbours agreed with was pulled off by its own patch
    # (another saddle or edge within reach): flagged even when its restart converged
    pulled = ever & (_dist(start, ref) <= limit)
    unstable = (~conv) | ran | pulled | (iso < MIN_ISOTROPY)
    px = np.where(ran[:, None] | ~np.isfinite(px), ref, px)
    return Refined(px, sigma, unstable, _dist(px, start))
