"""Step 5 — Perspective views: :class:`PerspectivePresenter` (rendering) and
:class:`PerspectivePage` (view)."""
from app.steps.perspective.presenter import PerspectivePresenter
from app.steps.perspective.view import PerspectivePage

__all__ = ["PerspectivePage", "PerspectivePresenter"]
