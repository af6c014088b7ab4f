"""Step "Mixed cameras": the presenter (state, core calls, background work) and its page.

    from app.steps.mixed import MixedPage, MixedPresenter
"""
from app.steps.mixed.presenter import DEMO_PAIR, MixedPresenter
from app.steps.mixed.view import MixedPage

__all__ = ["DEMO_PAIR", "MixedPage", "MixedPresenter"]
