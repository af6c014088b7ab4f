"""Sub-pixel chessboard corners refined in locally rectified patches, with an uncertainty.

    ref = refine_grid(gray, grid)       # grid (R, C, 2) px, as a finder returns it
    ref.pixels (R*C, 2) px, ref.sigma_px (R*C,) px, ref.unstable (R*C,) bool

Each corner is refined in the frame of the board around it: the homography
``H`` from board-local coordinates (the corner at (0, 0), its grid neighbours at
integer offsets, 1 = one square) to image pixels is fitted to the corner and its
up to 8 neighbours, so the local perspective and most of the lens distortion are
undone and the square edges through the corner are straight in the patch. The
patch (``S`` samples per square, S ≈ the image's square size in px) is resampled
from the image through ``H``, and the corner ``q`` is the point every edge pixel's
gradient is orthogonal to — the condition ``cornerSubPix`` solves,
``Σ w g gᵀ (p − q) = 0`` over patch pixels ``p`` with gradients ``g`` and a
Gaussian weight ``w`` — solved by iterating from the current estimate and
resampling. The refined corners give new homographies and the refinement is
repeated (:data:`OUTER`). ``q`` maps back to the image through ``H``.

Uncertainty: the image noise σₙ (:func:`image_noise`) propagated through that
solution: a gradient error δ moves the condition by ``Σ w g (p − q)ᵀ δ``, so
``cov(q) = σ_g² A⁻¹ (Σ w² |p − q|² g gᵀ) A⁻¹`` with ``A = Σ w g gᵀ`` and σ_g² = σₙ²/2
(central differences), mapped to image pixels by the Jacobian of ``H``;
``sigma_px`` is its RMS per axis, with :data:`SIGMA_FLOOR` added in quadrature.
Low contrast, blur and noise raise it.
A corner is ``unstable`` when the solve did not converge, moved more than
:data:`MAX_MOVE` of a square from where it started, or the patch is an edge rather
than a corner (``A``'s eigenvalue ratio below :data:`MIN_ISOTROPY`). The square is
measured on the finder's grid (the shorter side of the unit steps of the homography
fitted to the starting points at the corner), not on the refined one: a corner that
ran into a neighbouring corner or edge drags its own and its neighbours' refitted
homographies with it, which can make the refined squares as large as the run. A
corner that ran away keeps its refined position in ``pixels`` (flagged: the fits leave
it out, Review shows it; a run can also be a correction of a finder's corner half a
square off), and its starting point, not the run, enters its neighbours' refitted
homographies.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

OUTER = 2            # homography refits
INNER = 10           # iterations per homography (stop when every step < 0.01 patch px)
STEP_TOL = 0.05      # patch px: a corner whose last step is larger has not converged
HALF = 0.45          # largest half-window, in squares (neighbour corners are 1 square away)
HALF_MIN = 0.25      # smallest half-window, in squares (a quarter square of each edge to average)
EDGE_WINDOWS = 2.0   # half-window = this × the board's edge width (OpenCV's sharpness), clipped
MAX_MOVE = 0.4       # squares: a corner moving farther is unstable
MIN_ISOTROPY = 0.05  # min/max eigenvalue of Σ w g gᵀ below this: an edge, not a corner
WEIGHT_SIGMA = 0.7   # Gaussian pixel weight: sigma as a fraction of the half-window
SIGMA_FLOOR = 0.03   # px: the refinement's own error on noise-free renders, added in quadrature
S_RANGE = (12, 40)   # samples per square (patch px per square), from the image's scale
NB = 2               # neighbourhood half-size (grid steps) of the local map fits
INVERT_ITERS = 4     # Newton steps inverting a local map (quadratic convergence from ~0.1)
RESTARTS = 2         # further passes over the runaways only, each from its neighbours' prediction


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


def _neighbour_offsets(rows: int, cols: int):
    """For each corner: (N, K) indices of its (2·NB+1)² grid neighbours (−1 where off the
    grid) and (K, 2) their board offsets (dx = column step, dy = row step)."""
    dy, dx = np.mgrid[-NB:NB + 1, -NB:NB + 1]
    off = np.stack([dx.ravel(), dy.ravel()], 1).astype(float)
    r, c = np.mgrid[0:rows, 0:cols]
    rr = r.ravel()[:, None] + dy.ravel()[None, :]
    cc = c.ravel()[:, None] + dx.ravel()[None, :]
    ok = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
    return np.where(ok, rr * cols + cc, -1), off


def _monomials(x, y):
    """(..., 6) terms x, y, 1, x², x y, y² of board-local coordinates (the map's basis)."""
    return np.stack([x, y, np.ones_like(x), x * x, x * y, y * y], -1)


def local_maps(px: np.ndarray, rows: int, cols: int, skip=None, own: bool = True) -> np.ndarray:
    """(N, 3, 6) local maps board-local coordinates → image px, one per corner.

    A map is ``(u, v) = (M₀·m, M₁·m) / M₂·m`` over the monomials m = (x, y, 1, x², xy, y²)
    (:func:`_monomials`; the denominator has no quadratic terms): a homography (the
    first three columns) plus quadratic terms in the numerator, so the curvature that a
    lens's distortion gives the square edges through a corner is undone to second order
    (a homography maps lines to lines: it leaves a curved edge curved, and the
    gradient-orthogonality corner of a patch with curved edges is biased along the
    curvature — outwards on a fisheye, growing with the square size). Fitted by linear
    least squares (the DLT form, M₂·(0, 0, 1) = 1) to the corner's neighbours within
    :data:`NB` grid steps (at least 3 × 3 points, enough for the 14 unknowns); a grid
    with fewer than 3 rows or columns gets plain homographies.

    px: (R*C, 2) corners, row-major; skip: (R*C,) bool, corners left out of every fit
    (a skipped corner's own map is then its neighbours' prediction of it); own=False
    leaves every corner out of its own map's fit (a leave-one-out prediction). The fit is
    done in coordinates centred on the corner and scaled by the local spacing for
    conditioning."""
    nb, off = _neighbour_offsets(rows, cols)
    n = len(px)
    valid = nb >= 0
    if skip is not None:
        valid &= ~np.asarray(skip, bool)[np.where(valid, nb, 0)]
    if not own:
        valid[:, len(off) // 2] = False                             # offset (0, 0)
    p = px[np.where(valid, nb, 0)] - px[:, None, :]                  # (N, K, 2)
    scale = np.sqrt(np.sum(np.where(valid[..., None], p ** 2, 0), (1, 2))
                    / np.maximum(valid.sum(1) - 1, 1))               # (N,) ≈ spacing
    p = p / scale[:, None, None]
    m = np.broadcast_to(_monomials(off[:, 0], off[:, 1]), (n,) + off.shape[:1] + (6,))
    nq = 6 if min(rows, cols) >= 3 else 3                          # numerator terms
    zero = np.zeros(m.shape[:2] + (nq,))
    u, v = p[..., 0:1], p[..., 1:2]
    r1 = np.concatenate([m[..., :nq], zero, -u * m[..., :2], -u], -1)
    r2 = np.concatenate([zero, m[..., :nq], -v * m[..., :2], -v], -1)
    A = np.concatenate([r1, r2], 1) * np.concatenate([valid, valid], 1)[..., None]
    # the denominator's constant is 1 (the corner maps to the origin of the centred
    # coordinates, so it is not 0): the normal equations of the other unknowns
    AtA = A.transpose(0, 2, 1) @ A
    k = 2 * nq + 2
    try:
        sol = np.linalg.solve(AtA[:, :k, :k], -AtA[:, :k, k:])[..., 0]
    except np.linalg.LinAlgError:   # a degenerate neighbourhood (coincident corners)
        sol = (np.linalg.pinv(AtA[:, :k, :k]) @ -AtA[:, :k, k:])[..., 0]
    Mn = np.zeros((n, 3, 6))
    Mn[:, 0, :nq], Mn[:, 1, :nq] = sol[:, :nq], sol[:, nq:2 * nq]
    Mn[:, 2, :2], Mn[:, 2, 2] = sol[:, 2 * nq:], 1.0
    # back to image px: (u, v) = corner + scale · (u', v')
    M = np.empty_like(Mn)
    M[:, :2] = scale[:, None, None] * Mn[:, :2] + px[:, :, None] * Mn[:, 2:3]
    M[:, 2] = Mn[:, 2]
    return M


def _apply(M: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Board-local (N, ..., 2) → image px (N, ..., 2) through per-corner maps M (N, 3, 6)."""
    sh = xy.shape
    q = xy.reshape(len(M), -1, 2)
    h = np.einsum("nij,nkj->nki", M, _monomials(q[..., 0], q[..., 1]))
    return (h[..., :2] / h[..., 2:]).reshape(sh)


def _jacobian(M: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(N, 2, 2) d(image px)/d(board-local) of the maps M (N, 3, 6) at xy (N, 2)."""
    x, y = xy[:, 0], xy[:, 1]
    one, zero = np.ones_like(x), np.zeros_like(x)
    h = np.einsum("nij,nj->ni", M, _monomials(x, y))                         # (N, 3)
    dm = np.stack([np.stack([one, zero, zero, 2 * x, y, zero], -1),
                   np.stack([zero, one, zero, zero, x, 2 * y], -1)], -1)    # (N, 6, 2)
    dh = M @ dm                                                            # (N, 3, 2)
    return (dh[:, :2] - (h[:, :2] / h[:, 2:])[..., None] * dh[:, 2:3]) / h[:, 2, None, None]


def _invert(M: np.ndarray, px: np.ndarray) -> np.ndarray:
    """(N, 2) board-local points that the maps M (N, 3, 6) take to px (N, 2): Newton's
    method from the corner (the origin); the maps are near-affine over a square."""
    c = np.zeros((len(M), 2))
    for _ in range(INVERT_ITERS):
        r = _apply(M, c[:, None, :])[:, 0] - px
        c -= np.linalg.solve(_jacobian(M, c), r[..., None])[..., 0]
    return c


def _spacing(H: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(N,) px per square at board-local xy (N, 2): the shorter of H's two unit steps."""
    return np.linalg.norm(_jacobian(H, xy), axis=1).min(1)


def _scale(px: np.ndarray, rows: int, cols: int) -> int:
    """Samples per square: the median distance between grid neighbours, clipped."""
    g = px.reshape(rows, cols, 2)
    d = np.concatenate([np.linalg.norm(np.diff(g, axis=1), axis=2).ravel(),
                        np.linalg.norm(np.diff(g, axis=0), axis=2).ravel()])
    return int(np.clip(np.median(d), *S_RANGE))


def _patch_map(M, c, off, s):
    """Image px (x, y), each (n·P, P) float32, of the samples c + off / s (board-local)
    through the local maps M (n, 3, 6) (:func:`local_maps`), c (n, 2).

    off: (P, P, 2) offsets on a square lattice (x varies along columns, y along rows),
    so each of the map's three rows is a column term (x, x², the constant) plus a row
    term (y, y²) plus the x y term, summed by broadcasting in float32 (cv2.remap's map
    type); the denominator has no x y term."""
    n, m1 = len(M), off.shape[0]
    x = c[:, 0, None] + off[0, :, 0] / s                            # (n, P) along columns
    y = c[:, 1, None] + off[:, 0, 1] / s                            # (n, P) along rows
    col = (M[:, :, 0, None] * x[:, None] + M[:, :, 2, None]
           + M[:, :, 3, None] * x[:, None] ** 2).astype(np.float32)          # (n, 3, P)
    row = (M[:, :, 1, None] * y[:, None] + M[:, :, 5, None] * y[:, None] ** 2
           ).astype(np.float32)                                              # (n, 3, P)
    h = col[:, :, None, :] + row[:, :, :, None]                              # (n, 3, P, P)
    xy = (y[:, :, None] * x[:, None, :]).astype(np.float32)                   # (n, P, P)
    h[:, :2] += M[:, :2, 4, None, None].astype(np.float32) * xy[:, None]
    h[:, :2] /= h[:, 2:]
    return h[:, 0].reshape(-1, m1), h[:, 1].reshape(-1, m1)


def _weights(off, k):
    """(P², 7) columns w, w x, w y, w²|p|², w² x, w² y, w² over the inner patch pixels p."""
    x, y = off[1:-1, 1:-1, 0].ravel(), off[1:-1, 1:-1, 1].ravel()
    w = np.exp(-0.5 * (x ** 2 + y ** 2) / (WEIGHT_SIGMA * k) ** 2)
    w2 = w ** 2
    return np.stack([w, w * x, w * y, w2 * (x ** 2 + y ** 2), w2 * x, w2 * y, w2], 1)


def _gradient_products(img, H, c, off, s):
    """(n, 3, P²) products g_x², g_x g_y, g_y² (4 × the gradients' products: the gradients
    are doubled central differences) over the inner P×P pixels of the patches through
    H (n, 3, 3) centred on c (n, 2); off: (M, M, 2) sample offsets (patch px, one ring
    more than the inner pixels)."""
    n, m1 = len(H), off.shape[0]
    patch = cv2.remap(img, *_patch_map(H, c, off, s), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).reshape(n, m1, m1)
    ix = (patch[:, 1:-1, 2:] - patch[:, 1:-1, :-2]).reshape(n, -1)
    iy = (patch[:, 2:, 1:-1] - patch[:, :-2, 1:-1]).reshape(n, -1)
    gg = np.empty((n, 3, ix.shape[1]))
    for j, (a, b) in enumerate(((ix, ix), (ix, iy), (iy, iy))):
        np.multiply(a, b, out=gg[:, j], dtype=np.float32, casting="unsafe")
    return gg


def _step(gg, W):
    """One gradient-orthogonality step from :func:`_gradient_products` gg (n, 3, P²) and
    :func:`_weights` W: (step q (n, 2) patch px, A = Σ w g gᵀ (n, 2, 2), solvable (n,))."""
    n = len(gg)
    G = (gg.reshape(3 * n, gg.shape[2]) @ W[:, :3]).reshape(n, 3, 3) * 0.25  # one GEMM
    a11, a12, a22 = G[:, 0, 0], G[:, 1, 0], G[:, 2, 0]
    b1 = G[:, 0, 1] + G[:, 1, 2]
    b2 = G[:, 1, 1] + G[:, 2, 2]
    det = a11 * a22 - a12 ** 2
    ok = det > 1e-9 * np.maximum(a11 + a22, 1e-12) ** 2
    safe = np.where(ok, det, 1.0)
    q = np.where(ok[:, None], np.stack([(a22 * b1 - a12 * b2) / safe,
                                        (a11 * b2 - a12 * b1) / safe], 1), 0.0)
    return q, np.stack([a11, a12, a12, a22], 1).reshape(n, 2, 2), ok


def _spread(gg, q, W):
    """B = Σ w² |p − q|² g gᵀ (n, 2, 2) of the patches of gg (n, 3, P²) for corners q (n, 2)
    patch px (the noise term of the covariance; only for a corner's last step)."""
    n = len(gg)
    G = (gg.reshape(3 * n, gg.shape[2]) @ W[:, 3:]).reshape(n, 3, 4) * 0.25
    Bk = (G[..., 0] - 2 * q[:, 0, None] * G[..., 1] - 2 * q[:, 1, None] * G[..., 2]
          + np.sum(q ** 2, 1)[:, None] * G[..., 3])                   # (n, 3)
    return np.stack([Bk[:, 0], Bk[:, 1], Bk[:, 1], Bk[:, 2]], 1).reshape(n, 2, 2)


def _solve(img: np.ndarray, H: np.ndarray, s: int, c0: np.ndarray, half: float):
    """Gradient-orthogonality corner of each patch through H (N, 3, 3), iterating each
    corner from c0 (N, 2) board-local until its step is below 0.01 patch px (at most
    :data:`INNER` times); half: half-window in squares.

    Returns (c (N, 2) board-local corner, cov (N, 2, 2) in patch px² per unit gradient
    noise variance, converged (N,), isotropy (N,))."""
    n = len(H)
    k = int(np.ceil(half * s))
    t = np.arange(-k - 1, k + 2, dtype=np.float32)                  # one extra for gradients
    gy, gx = np.meshgrid(t, t, indexing="ij")
    off = np.stack([gx, gy], -1)
    W = _weights(off.astype(np.float64), k)
    c, step = c0.copy(), np.full(n, np.inf)
    A, B, ok = np.tile(np.eye(2), (n, 1, 1)), np.zeros((n, 2, 2)), np.zeros(n, bool)
    active = np.arange(n)
    for it in range(INNER):
        gg = _gradient_products(img, H[active], c[active], off, s)
        q, A[active], ok[active] = _step(gg, W)
        c[active] += q / s
        step[active] = np.linalg.norm(q, axis=1)
        last = ~(step[active] >= 0.01) | (it == INNER - 1)       # converged, NaN or the last
        B[active[last]] = _spread(gg[last], q[last], W)
        active = active[~last]
        if not len(active):
            break
    Ainv = np.linalg.inv(np.where(ok[:, None, None], A, np.eye(2)))
    cov = Ainv @ B @ Ainv
    ev = np.linalg.eigvalsh(A)
    iso = np.where(ok, ev[:, 0] / np.maximum(ev[:, 1], 1e-12), 0.0)
    return c, cov, (step < STEP_TOL) & ok, iso


def half_window(gray: np.ndarray, grid: np.ndarray) -> float:
    """Half-window in squares for a grid (R, C, 2) px: :data:`EDGE_WINDOWS` × the edge
    width OpenCV measures on the board (``estimateChessboardSharpness``), over the median
    square, clipped to [:data:`HALF_MIN`, :data:`HALF`]; :data:`HALF` where it cannot be
    measured.

    The window must hold the blurred profile of the edges through the corner (about an
    edge width either side); farther pixels add little edge but collect bias from what
    the local model does not capture (uneven lighting, the distortion beyond second
    order, neighbouring squares' blur), so a sharp board with big squares gets a window
    smaller than the room to its neighbours, a blurred one with small squares the room."""
    rows, cols = grid.shape[:2]
    try:
        sharp = cv2.estimateChessboardSharpness(
            np.asarray(gray, np.uint8) if gray.dtype != np.uint8 else gray, (cols, rows),
            grid.reshape(-1, 1, 2).astype(np.float32))[0][0]
    except cv2.error:
        return HALF
    d = np.concatenate([np.linalg.norm(np.diff(grid, axis=1), axis=2).ravel(),
                        np.linalg.norm(np.diff(grid, axis=0), axis=2).ravel()])
    half = EDGE_WINDOWS * float(sharp) / max(float(np.median(d)), 1e-9)
    return float(np.clip(half, HALF_MIN, HALF)) if np.isfinite(half) and half > 0 else HALF


def image_noise(img: np.ndarray) -> float:
    """Standard deviation of the image noise (grey levels), Immerkær's estimator (the mean
    absolute response to a Laplacian difference mask that cancels smooth structure),
    at least the quantisation noise 1/√12."""
    m = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
    img = np.asarray(img)
    if img.dtype == np.uint8:   # exact in int16 (|response| ≤ 16·255), 8× faster than float
        r = cv2.filter2D(img, cv2.CV_16S, m)[1:-1, 1:-1]
    else:
        r = cv2.filter2D(img.astype(np.float32), -1, m)[1:-1, 1:-1]
    mean_abs = cv2.norm(r, cv2.NORM_L1) / r.size
    return max(float(np.sqrt(np.pi / 2) / 6 * mean_abs), 12 ** -0.5)


def refine_grid(gray: np.ndarray, grid: np.ndarray) -> Refined:
    """Refine a detected chessboard grid (R, C, 2) px (R, C ≥ 2) in ``gray`` (H, W).

    See the module docstring for the method, the uncertainty and the unstable rule."""
    rows, cols = grid.shape[:2]
    start = grid.reshape(-1, 2).astype(float)
    img = np.ascontiguousarray(gray, dtype=np.float32)
    s = _scale(start, rows, cols)
    half = half_window(gray, start.reshape(rows, cols, 2))
    M = local_maps(start, rows, cols)
    limit = MAX_MOVE * _spacing(M, np.zeros((len(M), 2)))   # px, from the finder's grid
    n = len(start)
    px, ref, ran, ever = start.copy(), start.copy(), np.zeros(n, bool), np.zeros(n, bool)
    c, cov = np.zeros((n, 2)), np.zeros((n, 2, 2))
    conv, iso = np.zeros(n, bool), np.zeros(n)
    for it in range(OUTER + RESTARTS):
        todo = np.ones(n, bool) if it < OUTER else ran.copy()
        if not todo.any():
            break
        if it:  # refit on the refined corners without the runaways
            M = local_maps(np.where(ran[:, None], start, px), rows, cols, skip=ran)
        # a runaway restarts at its neighbours' prediction (its map's origin), judged from there
        c0 = np.where(ran[:, None], 0.0, _invert(M, px))[todo]
        c[todo], cov[todo], conv[todo], iso[todo] = _solve(img, M[todo], s, c0, half)
        px[todo] = _apply(M[todo], c[todo, None, :])[:, 0]
        ref[todo] = np.where(ran[todo, None], _apply(M[todo], np.zeros((todo.sum(), 1, 2)))[:, 0],
                             start[todo])
        ran[todo] = ~(np.linalg.norm(px[todo] - ref[todo], axis=1) <= limit[todo])
        if it == OUTER - 1:   # a corner far from its neighbours' prediction ran off too
            loo = local_maps(np.where(ran[:, None], start, px), rows, cols, skip=ran, own=False)
            ran |= ~(np.linalg.norm(px - _apply(loo, np.zeros((n, 1, 2)))[:, 0], axis=1) <= limit)
        ever |= ran
        Mc = M if it == 0 else np.where(todo[:, None, None], M, Mc)
    J = _jacobian(Mc, c) / s
    cov_px = (0.5 * image_noise(gray) ** 2) * (J @ cov @ J.transpose(0, 2, 1))
    sigma = np.sqrt(np.maximum(0.5 * np.trace(cov_px, axis1=1, axis2=2), 0.0) + SIGMA_FLOOR ** 2)
    # a runaway from a start its neighbours agreed with was pulled off by its own patch
    # (another saddle or edge within reach): flagged even when its restart converged
    pulled = ever & (np.linalg.norm(start - ref, axis=1) <= limit)
    unstable = (~conv) | ran | pulled | (iso < MIN_ISOTROPY)
    px = np.where(ran[:, None] | ~np.isfinite(px), ref, px)
    return Refined(px, sigma, unstable, np.linalg.norm(px - start, axis=1))
