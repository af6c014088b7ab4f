"""Raycal's error base: every failure that bad input or degenerate data can cause is a
``RaycalError``; any other exception (a numpy shape bug, a KeyError) is a defect and
propagates."""


class RaycalError(ValueError):
    """Base of every domain error of ``core``: bad input, degenerate data, a failed fit.

    It subclasses ``ValueError`` so that callers written against ``ValueError`` keep
    working; new code catches ``RaycalError`` (or a subclass), never ``ValueError``."""
