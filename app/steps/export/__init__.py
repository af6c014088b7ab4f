"""Step 6 — Export: :class:`ExportPresenter` (plans and writes the files) and
:class:`ExportPage` (view)."""
from app.steps.export.presenter import ExportPresenter
from app.steps.export.view import ExportPage

__all__ = ["ExportPage", "ExportPresenter"]
