"""The error of the structure-from-motion core: degenerate or bad input, one line."""
from core.errors import RaycalError


class SfmError(RaycalError):
    """Motion, triangulation or pose cannot be determined from the given rays (one-line reason)."""
