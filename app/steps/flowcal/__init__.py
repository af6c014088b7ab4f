"""The "Self-calibration" step from flow curves (docs/algorithms.md §8, §13 row 10):
presenter + view."""
from .presenter import FlowcalPresenter
from .view import FlowcalPage

__all__ = ["FlowcalPresenter", "FlowcalPage"]
