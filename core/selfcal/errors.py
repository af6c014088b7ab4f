"""The error of self-calibration: degenerate or insufficient input, refused with the reason."""
from ..errors import RaycalError


class SelfCalibrationError(RaycalError):
    """Self-calibration cannot proceed on this input (a one-line reason)."""
