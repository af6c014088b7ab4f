"""Camera models: one interface (:class:`CameraModel`) for parametric and generic models.

    from core.models import PinholeModel, model_from_dict
"""
from .base import (KINDS, CameraModel, ModelError, ParametricModel, model_from_dict,
                   register, registered_models)
from .pinhole import PinholeModel
from .fisheye import FisheyeModel
from .unified import UnifiedModel
from .division import DivisionModel
from .paracata import ParaCatadioptricModel

_LAZY_CLASSES = {"GenericModel": ".generic", "SplineModel": ".spline",
                 "SplineAxialModel": ".spline_lines", "SplineNoncentralModel": ".spline_lines"}

__all__ = [
    "KINDS", "CameraModel", "ModelError", "ParametricModel", "model_from_dict", "register",
    "registered_models", "PinholeModel", "FisheyeModel", "UnifiedModel", "DivisionModel",
    "ParaCatadioptricModel", "GenericModel", "SplineModel", "SplineAxialModel",
    "SplineNoncentralModel",
]


def __getattr__(name: str):
    """The generic and smooth models on first use (PEP 562): importing the parametric
    models does not load scipy."""
    if name in _LAZY_CLASSES:
        from importlib import import_module

        return getattr(import_module(_LAZY_CLASSES[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
