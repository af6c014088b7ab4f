"""Step 1 — Images & target: :class:`ImagesPresenter` (images, target, detection) and
:class:`ImagesPage` (view)."""
from app.steps.images.presenter import ImagesPresenter
from app.steps.images.view import ImagesPage

__all__ = ["ImagesPage", "ImagesPresenter"]
