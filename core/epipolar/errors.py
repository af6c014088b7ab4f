"""Exceptions of :mod:`core.epipolar`: each is a :class:`core.errors.RaycalError` with a
one-line reason."""
from __future__ import annotations

from core.errors import RaycalError


class EpipolarError(RaycalError):
    """Base class of the refusals of core.epipolar."""


class NoBilinearForm(EpipolarError):
    """The camera pair has no lifted bilinear epipolar constraint (docs/epipolar.md §2.2)."""


class TooFewCorrespondences(EpipolarError):
    """Fewer correspondences than the linear solver needs."""


class Degenerate(EpipolarError):
    """The data do not determine the matrix (a solution space of dimension > 1)."""


class Underdetermined(EpipolarError):
    """The inputs leave the calibration ambiguous (e.g. para intrinsics from one F)."""


class NoValidCamera(EpipolarError):
    """The estimated quantity corresponds to no real camera (negative radicand)."""
