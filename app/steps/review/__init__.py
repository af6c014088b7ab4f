"""Step 2 — Detection review: :class:`ReviewPresenter` (edits, re-detection) and
:class:`ReviewPage` (view)."""
from app.steps.review.presenter import ReviewPresenter
from app.steps.review.view import ReviewPage

__all__ = ["ReviewPage", "ReviewPresenter"]
