"""The pipeline steps of the workbench, one package each: ``X/presenter.py`` (state, core
calls, background jobs; no widgets) and ``X/view.py`` (the page's widgets); the package
exports both (``from app.steps.chaining import ChainingPage, ChainingPresenter``)."""
