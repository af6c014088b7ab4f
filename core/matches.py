"""The match set: per image, pixels matched to target points, with review status.

A :class:`MatchSet` is the data that flows from detection (``core.targets``) through
review (edit commands, ``core.edits``) into calibration (``core.calib``).

Synopsis::

    ms = MatchSet(target=spec_string, image_size=(w, h))
    ms.add_image(ImageMatches.new("img0", pixels, point_ids, points))
    for im in ms.accepted():                 # images not rejected
        px, X = im.active()                  # (M,2), (M,3) of points not rejected

Status codes (per point and per image): ``AUTO`` (as detected / imported),
``EDITED`` (changed by the user), ``REJECTED`` (excluded from calibration).
One target point id may appear at several pixels of one image (a rig or a mirror
system seen as one camera): nothing here assumes ids are unique within an image.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.errors import RaycalError

AUTO, EDITED, REJECTED = 0, 1, 2
STATUS_NAMES = {AUTO: "auto", EDITED: "edited", REJECTED: "rejected"}
# per-point quality flags (bit mask in ImageMatches.point_flags)
FLAG_REFINE_MOVED = 1       # sub-pixel refinement moved the detected point far
FLAG_RESIDUAL_OUTLIER = 2   # after calibration: its residual is an outlier
FLAG_UNSTABLE = 4           # sub-pixel refinement unstable (no convergence, an edge, a far move)
# observation weights (observation_weights): 1/sigma normalised to median 1, clipped here
WEIGHT_RANGE = (0.25, 2.0)


class MatchError(RaycalError):
    """Inconsistent observations (array lengths, duplicate image ids)."""


@dataclass
class ImageMatches:
    """Observations of one image (one target pose, "grid").

    pixels: (N, 2) float64 (u, v) px; point_ids: (N,) int64 target point ids;
    points: (N, 3) float64 target coordinates (target units, Z = 0 for planar targets);
    point_status: (N,) int8 of AUTO/EDITED/REJECTED; status: image status (same codes);
    detection: detector verdict (``ok``, ``partial``, ``no target``, ``unreadable``, …)
    with ``reason``; ``path``: the image file, if any; ``quality``: detector figures
    (coverage, sharpness, refinement residual …) as plain floats;
    point_flags: (N,) uint8 bit mask of FLAG_* quality flags (None → all zero);
    sigma_px: (N,) float64 standard error of each detected pixel (px, RMS per axis),
    NaN where unknown (imported, hand-placed, non-chessboard targets; None → all NaN).
    """

    image_id: str
    pixels: np.ndarray
    point_ids: np.ndarray
    points: np.ndarray
    point_status: np.ndarray
    status: int = AUTO
    detection: str = "ok"
    reason: str = ""
    path: str | None = None
    quality: dict = field(default_factory=dict)
    point_flags: np.ndarray | None = None
    sigma_px: np.ndarray | None = None

    def __post_init__(self):
        if self.point_flags is None:
            self.point_flags = np.zeros(len(self.pixels), np.uint8)
        if self.sigma_px is None:
            self.sigma_px = np.full(len(self.pixels), np.nan)

    @classmethod
    def new(cls, image_id, pixels, point_ids, points, **kw) -> "ImageMatches":
        px = np.asarray(pixels, float).reshape(-1, 2)
        ids = np.asarray(point_ids, np.int64).reshape(-1)
        X = np.asarray(points, float).reshape(-1, 3)
        if not (len(px) == len(ids) == len(X)):
            raise MatchError(f"image {image_id}: pixels, point_ids and points differ in length")
        status = np.asarray(kw.pop("point_status", np.zeros(len(px))), np.int8).reshape(-1)
        flags = np.asarray(kw.pop("point_flags", np.zeros(len(px))), np.uint8).reshape(-1)
        sigma = np.asarray(kw.pop("sigma_px", np.full(len(px), np.nan)), float).reshape(-1)
        if not (len(status) == len(flags) == len(sigma) == len(px)):
            raise MatchError(f"image {image_id}: point_status/point_flags/sigma_px differ in "
                             "length")
        return cls(str(image_id), px, ids, X, status, point_flags=flags, sigma_px=sigma, **kw)

    def __len__(self) -> int:
        return len(self.pixels)

    @property
    def active_mask(self) -> np.ndarray:
        return self.point_status != REJECTED

    def active(self) -> tuple[np.ndarray, np.ndarray]:
        """(pixels (M, 2), points (M, 3)) of the points not rejected."""
        m = self.active_mask
        return self.pixels[m], self.points[m]

    def copy(self) -> "ImageMatches":
        """A deep copy (arrays and quality dict copied)."""
        return ImageMatches(self.image_id, self.pixels.copy(), self.point_ids.copy(),
                            self.points.copy(), self.point_status.copy(), self.status,
                            self.detection, self.reason, self.path, dict(self.quality),
                            self.point_flags.copy(), self.sigma_px.copy())

    def same_as(self, other: "ImageMatches") -> bool:
        """Bit-for-bit equality of every field (arrays compared with their dtypes)."""
        def arr_eq(a, b):
            a, b = np.asarray(a), np.asarray(b)
            return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()

        def val_eq(a, b):
            if isinstance(a, float) and isinstance(b, float):
                return np.array(a).tobytes() == np.array(b).tobytes()
            return type(a) is type(b) and a == b

        return (isinstance(other, ImageMatches)
                and self.image_id == other.image_id and self.status == other.status
                and self.detection == other.detection and self.reason == other.reason
                and self.path == other.path
                and all(arr_eq(getattr(self, n), getattr(other, n)) for n in
                        ("pixels", "point_ids", "points", "point_status", "point_flags",
                         "sigma_px"))
                and self.quality.keys() == other.quality.keys()
                and all(val_eq(self.quality[k], other.quality[k]) for k in self.quality))


@dataclass
class MatchSet:
    """All images of a session, in insertion order (image ids are unique).

    target: the target spec string (``chessboard:9x6:25mm`` …) or "" for imported data;
    image_size: (width, height) px of the images, or None when unknown.
    """

    target: str = ""
    image_size: tuple[int, int] | None = None
    images: dict[str, ImageMatches] = field(default_factory=dict)

    def add_image(self, im: ImageMatches) -> None:
        if im.image_id in self.images:
            raise MatchError(f"duplicate image id {im.image_id!r}")
        self.images[im.image_id] = im

    def __getitem__(self, image_id: str) -> ImageMatches:
        return self.images[image_id]

    def __len__(self) -> int:
        return len(self.images)

    def same_as(self, other: "MatchSet") -> bool:
        """Bit-for-bit equality: target, image size, image order and every image."""
        return (isinstance(other, MatchSet) and self.target == other.target
                and self.image_size == other.image_size
                and list(self.images) == list(other.images)
                and all(a.same_as(b) for a, b in zip(self.images.values(),
                                                      other.images.values())))

    def copy(self) -> "MatchSet":
        """A deep copy."""
        return MatchSet(self.target, self.image_size,
                        {k: im.copy() for k, im in self.images.items()})

    def ids(self) -> list[str]:
        return list(self.images)

    def accepted(self) -> list[ImageMatches]:
        """Images usable for calibration: not rejected and with at least one active point."""
        return [im for im in self.images.values()
                if im.status != REJECTED and im.active_mask.any()]

    def n_observations(self) -> int:
        return int(sum(im.active_mask.sum() for im in self.accepted()))


def observation_weights(im: ImageMatches) -> np.ndarray:
    """(N,) weights of an image's observations for a weighted bundle adjustment.

    A weight multiplies the observation's pixel residual (so its squared cost is
    scaled by weight²). Rule: ``median(σ) / σ`` over the image's AUTO points with a
    known ``sigma_px``, clipped to :data:`WEIGHT_RANGE`; 1 where σ is unknown (NaN)
    and for EDITED points (the user placed or restored them); 0 for REJECTED points
    and for AUTO points flagged :data:`FLAG_UNSTABLE`.
    """
    n = len(im)
    w = np.ones(n)
    sigma = np.asarray(im.sigma_px, float)
    auto = im.point_status == AUTO
    known = auto & np.isfinite(sigma) & (sigma > 0) & ((im.point_flags & FLAG_UNSTABLE) == 0)
    if known.any():
        w[known] = np.clip(np.median(sigma[known]) / sigma[known], *WEIGHT_RANGE)
    w[auto & ((im.point_flags & FLAG_UNSTABLE) != 0)] = 0.0
    w[im.point_status == REJECTED] = 0.0
    return w
