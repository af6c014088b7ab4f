"""Size limits: what Raycal accepts before it allocates (docs/conventions.md → Limits).

An absurd size (a 100000x100000 chessboard, a 20000x20000 image, a dense pixel step of
0.001) would otherwise exhaust memory or run for hours; it is refused up front with a
:class:`LimitError` naming the limit. The limits are far above any real camera or
target, so no genuine input meets them.

Synopsis::

    check_image_size((w, h), "--size")          # LimitError if a side or the area is too big
    check_count(n, MAX_TARGET_POINTS, "target points")
"""
from __future__ import annotations

import math

from core.errors import RaycalError

#: largest image side in pixels (width or height)
MAX_IMAGE_SIDE = 16384
#: largest image area in pixels (e.g. 8192x8192)
MAX_IMAGE_PIXELS = 8192 * 8192
#: largest |u| or |v| of an observed pixel in a file
MAX_PIXEL_COORD = 1e6
#: most points of one target (e.g. a 300x300 chessboard)
MAX_TARGET_POINTS = 100_000
#: largest extent of a target, and largest square size / spacing, in target units
MAX_TARGET_EXTENT = 1e9
#: most observations a simulation may produce (grids x points per grid)
MAX_SIM_OBSERVATIONS = 20_000_000
#: largest noise sigma of a simulation (px, or target units with --dense)
MAX_NOISE = 1e6


class LimitError(RaycalError):
    """An input larger than Raycal's documented limits (one-line reason)."""


def check_image_size(size, what: str = "image size") -> tuple[int, int]:
    """(w, h) as ints if both are positive and within MAX_IMAGE_SIDE / MAX_IMAGE_PIXELS."""
    w, h = (int(x) for x in size)
    if w <= 0 or h <= 0:
        raise LimitError(f"{what} must be positive, got {w}x{h}")
    if w > MAX_IMAGE_SIDE or h > MAX_IMAGE_SIDE:
        raise LimitError(f"{what} {w}x{h} is too large: each side at most {MAX_IMAGE_SIDE} px")
    if w * h > MAX_IMAGE_PIXELS:
        raise LimitError(f"{what} {w}x{h} is too large: at most {MAX_IMAGE_PIXELS} pixels "
                         f"({w * h} asked)")
    return w, h


def check_count(n, limit: int, what: str) -> int:
    """``n`` if ``0 <= n <= limit``; LimitError otherwise (n may be a float estimate)."""
    if not (isinstance(n, int) or math.isfinite(n)) or n > limit:
        shown = f"{n:.3g}" if isinstance(n, float) else str(n)
        raise LimitError(f"too many {what}: {shown}, at most {limit}")
    return int(n)
