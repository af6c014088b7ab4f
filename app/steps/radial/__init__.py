"""The "Radial self-calibration" step (docs/algorithms.md §13 row 11): presenter + view."""
from .presenter import RadialPresenter
from .view import RadialPage

__all__ = ["RadialPresenter", "RadialPage"]
