"""The calibration error of :mod:`core.calib`.

``CalibrationError`` is raised, with a one-line reason, when the data cannot give a
calibration: too few grids or points, unknown image ids, options that do not apply to
the data (side flips on a 3D target), a start that does not fit. Degenerate linear
systems raise :class:`core.calib.degeneracy.DegenerateConfiguration` and a bundle
adjustment that cannot run :class:`core.calib.bundle.BundleError`; all three are
:class:`core.errors.RaycalError`.
"""
from core.errors import RaycalError


class CalibrationError(RaycalError):
    """The data cannot give a calibration (one-line reason)."""
