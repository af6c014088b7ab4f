"""Step "Structure from motion" (spec §7, GUI row 12): images of calibrated cameras →
matches (editable) → motion, triangulation, bundle adjustment → points and poses.

    from app.steps.sfm.view import SfmPage             # the page (widgets)
    from app.steps.sfm.presenter import SfmPresenter   # its state and jobs, headless

The package itself imports nothing, so that the command line (``app/commands/sfm.py``)
can use :mod:`app.steps.sfm.work` and :mod:`app.steps.sfm.figures` without Qt.
"""
