"""Edits of a match set as command objects, shared by the GUI's undo stack and scripts.

Synopsis::

    cmd = MovePoint("img3", 17, (412.25, 80.5))
    cmd.apply(ms)          # the point moves, its status becomes EDITED
    cmd.revert(ms)         # ms is bit-for-bit what it was before apply
    cmd.text               # "Move point 17 of img3" (for an Undo menu)

Every command validates its arguments when applied (:class:`EditError`, a
ValueError with a one-line reason) and remembers exactly what it replaced, so
``revert`` after ``apply`` restores the match set bit for bit. Commands must be
reverted in the reverse order of application (as an undo stack does). Arrays are
never modified in place: a command installs new arrays, so a copy of an
ImageMatches taken earlier (a snapshot) is never changed by an edit.

Point commands address a point by its *row index* in the image's arrays (the
same target id may occur at several pixels of one image).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.errors import RaycalError
from core.matches import AUTO, EDITED, REJECTED, ImageMatches, MatchSet


class EditError(RaycalError):
    """An edit that cannot be applied (unknown image, bad index …)."""


def _image(ms: MatchSet, image_id: str) -> ImageMatches:
    try:
        return ms.images[image_id]
    except KeyError:
        raise EditError(f"no image {image_id!r} in the match set") from None


def _check_index(im: ImageMatches, index: int) -> int:
    if not (0 <= int(index) < len(im)):
        raise EditError(f"image {im.image_id!r} has no point {index} (it has {len(im)})")
    return int(index)


def _pixel(pixel) -> np.ndarray:
    p = np.asarray(pixel, float).reshape(-1)
    if p.shape != (2,) or not np.isfinite(p).all():
        raise EditError(f"a pixel must be two finite numbers (u, v), got {pixel!r}")
    return p


_ROW_FIELDS = ("pixels", "point_ids", "points", "point_status", "point_flags", "sigma_px")


class Command:
    """Base class: ``apply(ms)``, ``revert(ms)`` and a human-readable ``text``."""

    text: str = ""

    def apply(self, ms: MatchSet) -> None:
        raise NotImplementedError

    def revert(self, ms: MatchSet) -> None:
        raise NotImplementedError


@dataclass
class MovePoint(Command):
    """Move point ``index`` of ``image_id`` to ``pixel`` (u, v); status becomes EDITED."""

    image_id: str
    index: int
    pixel: tuple
    _old: tuple | None = field(default=None, repr=False)

    @property
    def text(self) -> str:
        return f"Move point {self.index} of {self.image_id}"

    def apply(self, ms):
        im = _image(ms, self.image_id)
        i = _check_index(im, self.index)
        p = _pixel(self.pixel)
        self._old = (im.pixels, im.point_status)
        px, st = im.pixels.copy(), im.point_status.copy()
        px[i] = p
        st[i] = EDITED
        im.pixels, im.point_status = px, st

    def revert(self, ms):
        im = _image(ms, self.image_id)
        im.pixels, im.point_status = self._old


@dataclass
class SetPointStatus(Command):
    """Reject (``REJECTED``) or restore (``AUTO``/``EDITED``) point ``index``."""

    image_id: str
    index: int
    status: int
    _old: np.ndarray | None = field(default=None, repr=False)

    @property
    def text(self) -> str:
        verb = "Reject" if self.status == REJECTED else "Restore"
        return f"{verb} point {self.index} of {self.image_id}"

    def apply(self, ms):
        if self.status not in (AUTO, EDITED, REJECTED):
            raise EditError(f"unknown point status {self.status!r}")
        im = _image(ms, self.image_id)
        i = _check_index(im, self.index)
        self._old = im.point_status
        st = im.point_status.copy()
        st[i] = self.status
        im.point_status = st

    def revert(self, ms):
        _image(ms, self.image_id).point_status = self._old


class RejectPoint(SetPointStatus):
    """Exclude point ``index`` from calibration (kept, shown as rejected)."""

    def __init__(self, image_id: str, index: int):
        super().__init__(image_id, index, REJECTED)


class RestorePoint(SetPointStatus):
    """Include a rejected point again (status EDITED: the user decided)."""

    def __init__(self, image_id: str, index: int):
        super().__init__(image_id, index, EDITED)


@dataclass
class DeletePoint(Command):
    """Remove point row ``index`` of ``image_id`` altogether."""

    image_id: str
    index: int
    _old: tuple | None = field(default=None, repr=False)

    @property
    def text(self) -> str:
        return f"Delete point {self.index} of {self.image_id}"

    def apply(self, ms):
        im = _image(ms, self.image_id)
        i = _check_index(im, self.index)
        self._old = tuple(getattr(im, f) for f in _ROW_FIELDS)
        for f, a in zip(_ROW_FIELDS, self._old):
            setattr(im, f, np.delete(a, i, axis=0))

    def revert(self, ms):
        im = _image(ms, self.image_id)
        for f, a in zip(_ROW_FIELDS, self._old):
            setattr(im, f, a)


@dataclass
class AddPoint(Command):
    """Add an observation of target point ``point_id`` (coordinates ``point`` (3,)) at
    ``pixel`` in ``image_id``, appended as the last row, status EDITED.

    ``AddPoint.of_target(image_id, pixel, target, point_id)`` looks up the coordinates.
    """

    image_id: str
    pixel: tuple
    point_id: int
    point: tuple
    _old: tuple | None = field(default=None, repr=False)

    @classmethod
    def of_target(cls, image_id, pixel, target, point_id) -> "AddPoint":
        try:
            X = target.points_of([point_id])[0]
        except KeyError as e:
            raise EditError(str(e.args[0])) from None
        return cls(image_id, tuple(np.asarray(pixel, float)), int(point_id), tuple(X))

    @property
    def text(self) -> str:
        return f"Add point {self.point_id} to {self.image_id}"

    def apply(self, ms):
        im = _image(ms, self.image_id)
        p = _pixel(self.pixel)
        X = np.asarray(self.point, float).reshape(-1)
        if X.shape != (3,) or not np.isfinite(X).all():
            raise EditError(f"target coordinates must be three finite numbers, got {self.point!r}")
        self._old = tuple(getattr(im, f) for f in _ROW_FIELDS)
        rows = (p[None], np.array([int(self.point_id)], np.int64), X[None],
                np.array([EDITED], np.int8), np.zeros(1, np.uint8), np.full(1, np.nan))
        for f, a, r in zip(_ROW_FIELDS, self._old, rows):
            setattr(im, f, np.concatenate([a, r.astype(a.dtype)], axis=0))

    def revert(self, ms):
        im = _image(ms, self.image_id)
        for f, a in zip(_ROW_FIELDS, self._old):
            setattr(im, f, a)


@dataclass
class SetImageStatus(Command):
    """Reject (REJECTED) or restore (EDITED) a whole image."""

    image_id: str
    status: int
    _old: int | None = field(default=None, repr=False)

    @property
    def text(self) -> str:
        return f"{'Reject' if self.status == REJECTED else 'Restore'} image {self.image_id}"

    def apply(self, ms):
        if self.status not in (AUTO, EDITED, REJECTED):
            raise EditError(f"unknown image status {self.status!r}")
        im = _image(ms, self.image_id)
        self._old = im.status
        im.status = self.status

    def revert(self, ms):
        _image(ms, self.image_id).status = self._old


class RejectImage(SetImageStatus):
    """Exclude an image from calibration."""

    def __init__(self, image_id: str):
        super().__init__(image_id, REJECTED)


class RestoreImage(SetImageStatus):
    """Include a rejected image again (status EDITED)."""

    def __init__(self, image_id: str):
        super().__init__(image_id, EDITED)


@dataclass
class RedetectImage(Command):
    """Replace an image's matches by a new detection (e.g. with other settings).

    ``new``: the ImageMatches from :func:`core.targets.detect_image` for the same
    image id (its position in the match set is kept).
    """

    image_id: str
    new: ImageMatches
    _old: ImageMatches | None = field(default=None, repr=False)

    @property
    def text(self) -> str:
        return f"Re-detect {self.image_id}"

    def apply(self, ms):
        im = _image(ms, self.image_id)
        if self.new.image_id != self.image_id:
            raise EditError(f"re-detection of {self.image_id!r} carries image id "
                            f"{self.new.image_id!r}")
        self._old = im
        ms.images[self.image_id] = self.new.copy()

    def revert(self, ms):
        _image(ms, self.image_id)
        ms.images[self.image_id] = self._old


@dataclass
class Batch(Command):
    """Several commands as one undo step (applied in order, reverted in reverse)."""

    commands: list
    label: str = "Edit points"

    @property
    def text(self) -> str:
        return self.label

    def apply(self, ms):
        done = []
        try:
            for c in self.commands:
                c.apply(ms)
                done.append(c)
        except EditError:
            for c in reversed(done):
                c.revert(ms)
            raise

    def revert(self, ms):
        for c in reversed(self.commands):
            c.revert(ms)
