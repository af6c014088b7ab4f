"""The app's single door into ``core``: each pipeline function, found by name.

The steps call these functions (and the ``core`` data classes) and nothing else.
When a piece of the library is not part of this build, the call raises
:class:`Unavailable` with a one-line reason, which the step shows instead of its
content ("not available because …"). Nothing here computes: every function
forwards to ``core``.
"""
from __future__ import annotations

import importlib


class Unavailable(RuntimeError):
    """A ``core`` function this step needs is not in this build (one-line reason)."""


def _get(module: str, attr: str, feature: str):
    try:
        mod = importlib.import_module(module)
    except ImportError as e:
        raise Unavailable(f"{feature} is not available in this build "
                          f"({module} cannot be imported: {e})") from None
    fn = getattr(mod, attr, None)
    if fn is None:
        raise Unavailable(f"{feature} is not available in this build ({module}.{attr} is missing)")
    return fn


def missing(module: str, attr: str, feature: str) -> str | None:
    """None when ``module.attr`` can be used, else the one-line reason it cannot."""
    try:
        _get(module, attr, feature)
    except Unavailable as e:
        return str(e)
    return None


# --- targets and detection -------------------------------------------------------------------
def parse_target(spec: str):
    return _get("core.targets", "parse_target", "target detection")(spec)


def detect_options(d: dict):
    """``core.targets.DetectOptions`` from the GUI's plain dict (unknown keys ignored)."""
    cls = _get("core.targets", "DetectOptions", "target detection")
    fields = getattr(cls, "__dataclass_fields__", {})
    return cls(**{k: v for k, v in d.items() if k in fields})


def detect_images(paths, target, options=None, progress=None, cancel=None):
    fn = _get("core.targets", "detect_images", "target detection")
    return fn(list(paths), target, options, progress=progress, cancel=cancel)


def detect_image(path, target, options=None, image_id=None):
    fn = _get("core.targets", "detect_image", "re-detection")
    return fn(path, target, options, image_id=image_id)


def edits():
    """The module of match edit commands (``MovePoint``, ``DeletePoint``, …)."""
    _get("core.edits", "MovePoint", "editing matches")
    return importlib.import_module("core.edits")


# --- calibration ----------------------------------------------------------------------------------
def calibrate(matches, model: str, exclude=(), progress=None, cancel=None, **options):
    """Calibrate one model by name (``generic-central``, ``fisheye`` …) → Calibration.

    ``options`` are passed on only when the core function accepts them (e.g. ``flips``).
    """
    if model.startswith("generic-"):
        fn = _get("core.calib.chain", "calibrate_generic", "generic calibration")
        args = (matches, model.split("-", 1)[1])
    else:
        fn = _get("core.calib.compare", "calibrate", "calibration")
        args = (matches, model)
    import inspect

    accepted = inspect.signature(fn).parameters
    extra = {k: v for k, v in options.items() if k in accepted and v}
    return fn(*args, image_size=matches.image_size, exclude=tuple(exclude),
              progress=progress, cancel=cancel, **extra)


def accepts(model: str, option: str) -> bool:
    """Does the core calibration of ``model`` take keyword ``option`` (``flips`` …)?"""
    import inspect

    try:
        fn = (_get("core.calib.chain", "calibrate_generic", "generic calibration")
              if model.startswith("generic-") else
              _get("core.calib.compare", "calibrate", "calibration"))
    except Unavailable:
        return False
    return option in inspect.signature(fn).parameters


def calibration_from_dict(d: dict):
    return _get("core.calib.result", "Calibration", "reading calibrations").from_dict(d)


def model_names() -> tuple[str, ...]:
    return tuple(_get("core.calib.compare", "MODELS", "model comparison"))


def compare_models(matches, models=None, cv: bool = True, progress=None, cancel=None):
    fn = _get("core.calib.compare", "compare_models", "model comparison")
    return fn(matches, models, image_size=matches.image_size, cv=cv, progress=progress,
              cancel=cancel)


def comparison_from_dict(d: dict, calibrations: dict):
    """Rebuild a ``Comparison`` from its ``to_dict()`` and the session's calibrations."""
    cls = _get("core.calib.compare", "Comparison", "model comparison")
    rows = list(d["models"])
    return cls(rows=rows, calibrations={r["model"]: calibrations[r["model"]]
                                        for r in rows if r["model"] in calibrations},
               failed=dict(d.get("failed") or {}), recommended=d.get("recommended"),
               reason=str(d.get("reason", "")))


# --- synthesis and export ------------------------------------------------------------------
def pinhole_view(size, fov, yaw, pitch, roll=0.0):
    cls = _get("core.synth", "PinholeView", "perspective views")
    return cls.make(size, fov=fov, yaw=yaw, pitch=pitch, roll=roll)


def perspective_map(model, view, step=None, tol=None):
    """``core.synth.perspective_map`` (a cached ``RemapTable``); None = the core's defaults."""
    fn = _get("core.synth", "perspective_map", "perspective views")
    return fn(model, view, step) if tol is None else fn(model, view, step, tol=tol)


def projects_in_closed_form(model) -> bool:
    """Parametric models project in closed form; generic ones by search (slower)."""
    return isinstance(model, _get("core.models.base", "ParametricModel", "camera models"))


def require_central(model) -> None:
    _get("core.synth.perspective", "require_central", "perspective views")(model)


def depth_view_map(model, view, depth, surface="plane", center=None, step=None, tol=None):
    """``core.synth.noncentral.depth_view_map``: a view of an axial or non-central model,
    exact only for a scene on ``surface`` at ``depth``; None = the core's defaults."""
    fn = _get("core.synth.noncentral", "depth_view_map", "views of non-central cameras")
    kw = {} if tol is None else {"tol": tol}
    return fn(model, view, depth, surface, center, step, **kw)


def approximate_center(model):
    """(3,) model-frame viewpoint of an axial or non-central model (its rays' nearest point)."""
    return _get("core.synth.noncentral", "approximate_center", "views of non-central cameras")(model)


def exactness_note(kind: str, surface: str, depth: float) -> str:
    """The core's sentence saying a non-central view is exact only at that depth."""
    note = _get("core.synth.noncentral", "EXACTNESS_NOTE", "views of non-central cameras")
    return note.format(kind=kind, surface=surface, depth=depth)


def ray_table(calibration, frame=None, dense=False, step=1):
    return _get("core.io.raytable", "ray_table", "ray-table export")(
        calibration, frame=frame, dense=dense, step=step)


def save_ray_table(path, table):
    return _get("core.io.raytable", "save_ray_table", "ray-table export")(path, table)


def save_model(path, model):
    return _get("core.io.model_io", "save_model", "model export")(path, model)


def undistort_image(model, image, view):
    return _get("core.synth", "undistort_image", "undistortion")(model, image, view)


def write_image(path, image_rgb) -> None:
    """Encode an RGB image by the file's extension and write it atomically."""
    import cv2

    atomic = _get("core.io.atomic", "atomic_write_bytes", "image export")
    img = image_rgb if image_rgb.ndim == 2 else cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(str(path)[str(path).rfind("."):] or ".png", img)
    if not ok:
        raise ValueError(f"cannot encode {path}")
    atomic(path, buf.tobytes())
