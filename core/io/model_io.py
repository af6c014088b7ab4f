"""Camera model files: Raycal JSON, OpenCV ``FileStorage`` YAML, COLMAP ``cameras.txt``.

Synopsis::

    save_model("cam.json", model)          # any model: CameraModel.to_dict(), exact
    save_model("cam.yaml", model)          # pinhole / fisheye: OpenCV FileStorage
    save_model("cameras.txt", model)       # pinhole / fisheye: COLMAP camera line
    model = load_model("cam.yaml")         # any of the three back into a CameraModel

OpenCV YAML (written with ``cv2.FileStorage``, read by :mod:`core.io.cvyaml`, which
refuses malformed text where ``cv2.FileStorage`` may crash): ``model`` (``pinhole`` or ``fisheye``),
``camera_matrix`` (3x3), ``distortion_coefficients`` (1x5 ``k1 k2 p1 p2 k3`` for
pinhole, as ``cv2.calibrateCamera``; 1x4 ``k1..k4`` for fisheye, as
``cv2.fisheye.calibrate``), ``image_size`` (1x2: width, height); for a fisheye
with a limited valid angle also ``theta_max`` (rad; OpenCV readers ignore it).

COLMAP: ``OPENCV`` (``fx fy cx cy k1 k2 p1 p2``; ``FULL_OPENCV`` when k3 ≠ 0) and
``OPENCV_FISHEYE`` (``fx fy cx cy k1 k2 k3 k4``). COLMAP puts the image origin at
the top-left *corner* of the top-left pixel, so its principal point is ours + 0.5.

Models that none of the formats represents (unified, division, generic, …) are
refused with a one-line reason; :mod:`core.convert` fits a pinhole or fisheye
model to them first.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

from core.errors import RaycalError
from core.models import FisheyeModel, PinholeModel, model_from_dict
from core.models.base import CameraModel, ModelError

from .atomic import atomic_write_text
from .cvyaml import CvYamlError, read_cv_yaml

YAML_MODELS = ("pinhole", "fisheye")


class ModelFileError(RaycalError):
    """A model file cannot be written or read as asked (one-line reason)."""


def model_format(path) -> str:
    """``json``, ``yaml`` or ``colmap`` from a file name (``*.txt`` is COLMAP)."""
    ext = Path(path).suffix.lower()
    if ext == ".json":
        return "json"
    if ext in (".yaml", ".yml"):
        return "yaml"
    if ext == ".txt":
        return "colmap"
    raise ModelFileError(f"model file {path}: use .json, .yaml/.yml or cameras.txt")


# --- writing ---------------------------------------------------------------------------
def model_json(model: CameraModel) -> str:
    """``json.dumps(model.to_dict())`` (floats by repr: exact round trip)."""
    return json.dumps(model.to_dict(), indent=1, allow_nan=False) + "\n"


def model_yaml(model: CameraModel) -> str:
    """OpenCV FileStorage YAML text of a pinhole or fisheye model."""
    _require(model, "OpenCV YAML")
    fs = cv2.FileStorage("model.yaml", cv2.FILE_STORAGE_WRITE | cv2.FILE_STORAGE_MEMORY)
    fs.write("model", model.name)
    fs.write("camera_matrix", model.camera_matrix())
    fs.write("distortion_coefficients", model.dist_coeffs().reshape(1, -1))
    fs.write("image_size", np.array([model.image_size], dtype=np.int32))
    if getattr(model, "theta_max", None) is not None:
        fs.write("theta_max", float(model.theta_max))
    return fs.releaseAndGetString()


def colmap_line(model: CameraModel, camera_id: int = 1) -> str:
    """One COLMAP ``cameras.txt`` data line for a pinhole or fisheye model."""
    _require(model, "COLMAP camera")
    w, h = model.image_size
    head = [model.fx, model.fy, model.cx + 0.5, model.cy + 0.5]
    if model.name == "fisheye":
        name, params = "OPENCV_FISHEYE", head + [model.k1, model.k2, model.k3, model.k4]
    elif model.k3 == 0:
        name, params = "OPENCV", head + [model.k1, model.k2, model.p1, model.p2]
    else:
        name = "FULL_OPENCV"
        params = head + [model.k1, model.k2, model.p1, model.p2, model.k3, 0.0, 0.0, 0.0]
    return " ".join([str(int(camera_id)), name, str(w), str(h)] + [repr(float(p)) for p in params])


def colmap_text(model: CameraModel, camera_id: int = 1) -> str:
    return ("# Camera list with one line of data per camera:\n"
            "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
            "# Number of cameras: 1\n" + colmap_line(model, camera_id) + "\n")


def _require(model: CameraModel, what: str) -> None:
    if getattr(model, "name", None) not in YAML_MODELS:
        raise ModelFileError(
            f"a {getattr(model, 'name', type(model).__name__)} model has no {what} form "
            "(pinhole and fisheye only); save it as .json, or convert it to pinhole or "
            "fisheye first")


def save_model(path, model: CameraModel) -> Path:
    """Write ``model`` in the format given by the file name (see :func:`model_format`).
    Atomic; ``core.io.atomic.WriteError`` when the file cannot be written."""
    fmt = model_format(path)
    text = {"json": model_json, "yaml": model_yaml, "colmap": colmap_text}[fmt](model)
    return atomic_write_text(path, text)


# --- reading ---------------------------------------------------------------------------
def load_model(path, camera_id: int | None = None) -> CameraModel:
    """Read a model written by :func:`save_model` (or by OpenCV / COLMAP).

    camera_id: for a COLMAP file with several cameras, which one (default: the first).
    Raises ModelFileError with the reason on a missing or malformed file.
    """
    path = Path(path)
    fmt = model_format(path)
    if not path.is_file():
        raise ModelFileError(f"model file {path} does not exist")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ModelFileError(f"model file {path} cannot be read: {e}") from None
    try:
        if fmt == "json":
            return model_from_dict(json.loads(text))
        if fmt == "yaml":
            return _parse_yaml(text)
        return _parse_colmap(text, camera_id)
    except json.JSONDecodeError as e:
        raise ModelFileError(f"model file {path} is not valid JSON: {e}") from None
    except (ModelError, ModelFileError) as e:
        raise ModelFileError(f"model file {path}: {e}") from None


def _parse_yaml(text: str) -> CameraModel:
    # read in Python (core/io/cvyaml.py): cv2.FileStorage can abort the process on
    # malformed input
    try:
        doc = read_cv_yaml(text)
    except CvYamlError as e:
        raise ModelFileError(f"not an OpenCV FileStorage YAML camera file: {e}") from None
    K, D, S = (doc.get(k) for k in ("camera_matrix", "distortion_coefficients", "image_size"))
    for key, value in (("camera_matrix", K), ("distortion_coefficients", D), ("image_size", S)):
        if value is not None and not isinstance(value, np.ndarray):
            raise ModelFileError(f"{key} must be an OpenCV matrix (!!opencv-matrix)")
    name = doc.get("model")
    if name is not None and not isinstance(name, str):
        raise ModelFileError("model must be a string (pinhole or fisheye)")
    name = name or ("fisheye" if D is not None and D.size == 4 else "pinhole")
    theta_max = doc.get("theta_max")
    if theta_max is not None and (isinstance(theta_max, str) or not math.isfinite(theta_max)):
        raise ModelFileError("theta_max must be a finite number (radians)")
    theta_max = None if theta_max is None else float(theta_max)
    if K is None or K.shape != (3, 3) or D is None or S is None or S.size != 2:
        raise ModelFileError("needs camera_matrix (3x3), distortion_coefficients and image_size")
    K, D, S = (np.asarray(a, float) for a in (K, D, S))
    if not (np.isfinite(K).all() and np.isfinite(D).all() and np.isfinite(S).all()):
        raise ModelFileError("camera_matrix, distortion_coefficients and image_size must be "
                             "finite")
    if K[0, 1] != 0:
        raise ModelFileError("a camera matrix with skew is not supported")
    if (S != np.round(S)).any() or (S <= 0).any() or (S > 2**31 - 1).any():
        raise ModelFileError(f"image_size must be two positive integers, got {S.ravel().tolist()}")
    size = tuple(int(x) for x in S.ravel())
    D = D.ravel().astype(float)
    intr = dict(fx=float(K[0, 0]), fy=float(K[1, 1]), cx=float(K[0, 2]), cy=float(K[1, 2]),
                image_size=size)
    if name == "fisheye":
        if D.size != 4:
            raise ModelFileError(f"fisheye distortion needs 4 coefficients, got {D.size}")
        return FisheyeModel(**intr, k1=D[0], k2=D[1], k3=D[2], k4=D[3], theta_max=theta_max)
    if name == "pinhole":
        if D.size not in (4, 5) and not (D.size > 5 and not D[5:].any()):
            raise ModelFileError(f"pinhole distortion needs 4 or 5 coefficients, got {D.size}")
        D = np.concatenate([D, np.zeros(5)])[:5]
        return PinholeModel(**intr, k1=D[0], k2=D[1], p1=D[2], p2=D[3], k3=D[4])
    raise ModelFileError(f"unknown model {name!r} (pinhole or fisheye)")


COLMAP_PARAMS = {"SIMPLE_PINHOLE": 3, "PINHOLE": 4, "SIMPLE_RADIAL": 4, "RADIAL": 5,
                 "OPENCV": 8, "FULL_OPENCV": 12, "OPENCV_FISHEYE": 8}


def _parse_colmap(text: str, camera_id: int | None) -> CameraModel:
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        f = line.split()
        if len(f) < 4:
            raise ModelFileError(f"line {lineno}: expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS")
        try:
            cid, w, h = int(f[0]), int(f[2]), int(f[3])
            p = [float(x) for x in f[4:]]
        except ValueError:
            raise ModelFileError(f"line {lineno}: non-numeric entry") from None
        if camera_id is not None and cid != camera_id:
            continue
        return _colmap_model(f[1], (w, h), p, lineno)
    raise ModelFileError("no camera line" if camera_id is None else f"no camera {camera_id}")


def _colmap_model(name: str, size, p: list[float], lineno: int) -> CameraModel:
    n = COLMAP_PARAMS.get(name)
    if n is None:
        raise ModelFileError(f"line {lineno}: COLMAP model {name} is not supported "
                             f"({', '.join(COLMAP_PARAMS)})")
    if len(p) != n or not all(math.isfinite(x) for x in p):
        raise ModelFileError(f"line {lineno}: {name} needs {n} finite parameters, got {len(p)}")
    if name in ("SIMPLE_PINHOLE", "SIMPLE_RADIAL", "RADIAL"):
        f, cx, cy, *k = p
        fx = fy = f
    else:
        fx, fy, cx, cy, *k = p
    intr = dict(fx=fx, fy=fy, cx=cx - 0.5, cy=cy - 0.5, image_size=size)
    if name == "OPENCV_FISHEYE":
        return FisheyeModel(**intr, k1=k[0], k2=k[1], k3=k[2], k4=k[3])
    if name == "FULL_OPENCV" and any(k[5:]):
        raise ModelFileError(f"line {lineno}: FULL_OPENCV with k4..k6 ≠ 0 (rational "
                             "distortion) is not representable")
    k = (list(k) + [0.0] * 5)[:5]
    return PinholeModel(**intr, k1=k[0], k2=k[1], p1=k[2], p2=k[3], k3=k[4])
