"""Step 3 — Pose chaining: :class:`ChainingPresenter` (state, calls) and :class:`ChainingPage` (view)."""
from app.steps.chaining.presenter import ChainingPresenter
from app.steps.chaining.view import ChainingPage

__all__ = ["ChainingPage", "ChainingPresenter"]

