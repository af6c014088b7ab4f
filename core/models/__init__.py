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
from .generic import GenericModel
from .spline import SplineModel

__all__ = [
    "KINDS", "CameraModel", "ModelError", "ParametricModel", "model_from_dict", "register",
    "registered_models", "PinholeModel", "FisheyeModel", "UnifiedModel", "DivisionModel",
    "ParaCatadioptricModel", "GenericModel", "SplineModel",
]
