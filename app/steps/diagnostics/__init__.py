"""Step 5 — Calibration diagnostics: :class:`DiagnosticsPresenter` (state, calls) and
:class:`DiagnosticsPage` (view)."""
from app.steps.diagnostics.presenter import DiagnosticsPresenter
from app.steps.diagnostics.view import DiagnosticsPage

__all__ = ["DiagnosticsPage", "DiagnosticsPresenter"]
