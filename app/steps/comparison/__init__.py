"""Step 4 — Model comparison: :class:`ComparisonPresenter` (state, calls) and
:class:`ComparisonPage` (view)."""
from app.steps.comparison.presenter import ComparisonPresenter
from app.steps.comparison.view import ComparisonPage

__all__ = ["ComparisonPage", "ComparisonPresenter"]
