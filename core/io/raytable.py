"""Ray tables: the calibrated rays, exported as NPZ or CSV (ARCHITECTURE.md → Files).

Synopsis::

    table = ray_table(calibration, frame="grid:0", dense=True)   # dict of arrays
    save_ray_table("rays.npz", table)        # or "rays.csv": u,v,ox,oy,oz,dx,dy,dz
    same = load_ray_table("rays.npz")        # exact round trip

NPZ entries:

* ``kind`` (str: central / axial / noncentral), ``frame`` (str, the frame of every
  3D quantity below);
* ``pixels (N, 2)``, ``origins (N, 3)``, ``directions (N, 3)`` unit: for a generic
  model its calibrated pixels, for a parametric model every ``step``-th integer
  pixel where the model is defined; the rays are ``model.unproject(pixels)``
  expressed in ``frame``;
* ``target_R (K, 3, 3)``, ``target_t (K, 3)``, ``target_ids (K,)`` (str): the target
  poses in ``frame``, ``X_frame = target_R @ X_target + target_t``;
* central: ``center (3,)``; axial: ``axis_point (3,)``, ``axis_dir (3,)`` unit;
* dense: ``origin_map (H, W, 3)``, ``direction_map (H, W, 3)``, the rays at every
  integer pixel, NaN where the model is undefined (outside the calibrated area).

CSV: header ``u,v,ox,oy,oz,dx,dy,dz`` and one row per ray (the dense maps when
``dense``, row-major, NaN rows included), every number written with 17 significant
digits so that reading it back is exact.

Frames: ``grid:K`` is the coordinate frame of the K-th posed target (its pose maps
it into the model frame; ``grid:0`` is a generic calibration's own frame);
``camera`` puts the optical centre at the origin with z along the ray of the
image centre (:func:`core.synth.maps.camera_frame`) — central models only.
"""
from __future__ import annotations

import io
import re
import zipfile
import zlib
from pathlib import Path

import numpy as np

from core.errors import RaycalError
from core.models.base import CameraModel
from core.synth.maps import camera_frame

from .atomic import atomic_save_npz, atomic_write_text

CSV_HEADER = "u,v,ox,oy,oz,dx,dy,dz"


class RayTableError(RaycalError):
    """A ray table cannot be made, written or read as asked (one-line reason)."""


def frame_transform(model: CameraModel, model_frame: str, frame: str, R: np.ndarray,
                    t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A (3, 3), b (3,)) with ``X_frame = A @ (X_model - b)``.

    model_frame: the frame the model and the poses ``R (K,3,3)``, ``t (K,3)`` are in.
    frame: ``grid:K`` (index into the poses) or ``camera``.
    """
    if frame == model_frame:
        return np.eye(3), np.zeros(3)
    m = re.fullmatch(r"grid:(\d+)", frame)
    if m:
        k = int(m.group(1))
        if k >= len(R):
            raise RayTableError(f"frame {frame}: the calibration has {len(R)} target poses")
        return np.asarray(R[k], float).T, np.asarray(t[k], float)
    if frame == "camera":
        if model.kind != "central":
            raise RayTableError(f"frame camera needs a central model; this one is {model.kind}")

        c, Rc = camera_frame(model)
        return Rc.T, c
    raise RayTableError(f"unknown frame {frame!r}; use grid:K or camera")


def table_pixels(model: CameraModel, step: int = 1) -> np.ndarray:
    """(N, 2) pixels of the sparse table: the calibrated pixels of a generic model,
    else every ``step``-th integer pixel of the image."""
    px = getattr(model, "pixels", None)
    if px is not None:
        return np.asarray(px, float)
    w, h = model.image_size
    uu, vv = np.meshgrid(np.arange(0, w, step, dtype=float), np.arange(0, h, step, dtype=float))
    return np.column_stack([uu.ravel(), vv.ravel()])


def dense_rays(model: CameraModel, chunk: int = 65536) -> tuple[np.ndarray, np.ndarray]:
    """Rays at every integer pixel: (origin_map (H, W, 3), direction_map (H, W, 3)),
    model frame, NaN where the model is undefined."""
    w, h = model.image_size
    uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    px = np.column_stack([uu.ravel(), vv.ravel()])
    o = np.empty((len(px), 3))
    d = np.empty((len(px), 3))
    for i in range(0, len(px), chunk):
        o[i:i + chunk], d[i:i + chunk] = model.unproject(px[i:i + chunk])
    return o.reshape(h, w, 3), d.reshape(h, w, 3)


def ray_table(calibration=None, *, model: CameraModel | None = None, R=None, t=None,
              target_ids=None, model_frame: str | None = None, frame: str | None = None,
              dense: bool = False, step: int = 1) -> dict:
    """The ray table of a calibration (or of a bare model with optional poses).

    calibration: a :class:`core.calib.result.Calibration` (its ``model``, ``frame``,
        ``image_ids``, ``R``, ``t``); or give ``model`` (+ ``R (K,3,3)``, ``t (K,3)``,
        ``target_ids (K,)``, ``model_frame``: for a model alone ``camera`` if it is
        central, else ``model``, its own frame).
    frame: output frame (default: the model's own frame).
    dense: add ``origin_map``/``direction_map`` at every pixel.
    step: pixel step of a parametric model's sparse table.
    Returns a dict of numpy arrays as described in the module docstring.
    """
    if calibration is not None:
        model, R, t = calibration.model, calibration.R, calibration.t
        target_ids, model_frame = calibration.image_ids, calibration.frame
    if model is None:
        raise RayTableError("a ray table needs a calibration or a model")
    model_frame = model_frame or ("camera" if model.kind == "central" else "model")
    R = np.zeros((0, 3, 3)) if R is None else np.asarray(R, float).reshape(-1, 3, 3)
    t = np.zeros((0, 3)) if t is None else np.asarray(t, float).reshape(-1, 3)
    ids = np.array([str(i) for i in (target_ids if target_ids is not None else range(len(R)))])
    if not (len(R) == len(t) == len(ids)):
        raise RayTableError("target_R, target_t and target_ids must have the same length")
    frame = frame or model_frame
    A, b = frame_transform(model, model_frame, frame, R, t)

    same = frame == model_frame          # no arithmetic at all: the model's own numbers

    def pts(x):
        return np.array(x, float) if same else (x - b) @ A.T

    def vecs(x):
        return np.array(x, float) if same else x @ A.T

    pixels = table_pixels(model, step)
    om = dm = None
    if dense:
        om, dm = dense_rays(model)
    if dm is not None and getattr(model, "pixels", None) is None and step == 1:
        o, d = om.reshape(-1, 3), dm.reshape(-1, 3)          # the same pixels: reuse
    else:
        o, d = model.unproject(pixels)
    keep = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
    out = {
        "kind": np.array(model.kind), "frame": np.array(frame),
        "pixels": pixels[keep], "origins": pts(o[keep]), "directions": vecs(d[keep]),
        "target_R": R.copy() if same or not len(R) else np.einsum("ij,kjl->kil", A, R),
        "target_t": pts(t), "target_ids": ids,
    }
    if model.kind == "central":
        c = getattr(model, "center", None)
        out["center"] = pts(np.zeros(3) if c is None else np.asarray(c, float))
    elif model.kind == "axial":
        ap, ad = getattr(model, "axis_point", None), getattr(model, "axis_dir", None)
        if ap is None or ad is None:
            raise RayTableError("an axial model without axis_point/axis_dir")
        ad = np.asarray(ad, float)
        out["axis_point"] = pts(np.asarray(ap, float))
        out["axis_dir"] = vecs(ad / np.linalg.norm(ad))
    if dense:
        out["origin_map"] = pts(om)
        out["direction_map"] = vecs(dm)
    return out


def save_ray_table(path, table: dict) -> Path:
    """Write ``table`` to ``path``: ``.npz`` (every entry) or ``.csv`` (the rays, or the
    dense maps when present). Atomic; raises ``core.io.atomic.WriteError`` (an
    OSError with a one-line reason) when the file cannot be written."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext == ".npz":
        return atomic_save_npz(path, **table)
    if ext == ".csv":
        return atomic_write_text(path, _csv_text(table))
    raise RayTableError(f"ray table {path}: use a .npz or .csv file name")


def _csv_text(table: dict) -> str:
    if "direction_map" in table:
        h, w = table["direction_map"].shape[:2]
        uu, vv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
        px = np.column_stack([uu.ravel(), vv.ravel()])
        o, d = table["origin_map"].reshape(-1, 3), table["direction_map"].reshape(-1, 3)
    else:
        px, o, d = table["pixels"], table["origins"], table["directions"]
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack([px, o, d]), fmt="%.17g", delimiter=",",
               header=CSV_HEADER, comments="")
    return buf.getvalue()


def load_ray_table(path) -> dict:
    """Read a ray table written by :func:`save_ray_table`.

    ``.npz`` -> the same dict (strings as 0-d arrays); ``.csv`` -> ``pixels``,
    ``origins``, ``directions`` (N rows as written). Raises RayTableError with the
    reason on a missing, unreadable or malformed file: a damaged archive, a missing
    entry, an entry of the wrong shape or type, or a CSV that is not UTF-8 text of
    8 numbers per row."""
    path = Path(path)
    if not path.is_file():
        raise RayTableError(f"ray table {path} does not exist")
    ext = path.suffix.lower()
    if ext == ".npz":
        try:
            z = np.load(path, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise RayTableError(f"ray table {path} is a single array, not an NPZ archive")
            with z:
                table = {k: z[k] for k in z.files}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error,
                NotImplementedError) as e:
            if isinstance(e, RayTableError):
                raise
            reason = (str(e).splitlines() or [type(e).__name__])[0][:200]
            raise RayTableError(f"ray table {path} is not a readable NPZ file: {reason}") from None
        problem = _npz_problem(table)
        if problem:
            raise RayTableError(f"ray table {path}: {problem}")
        return table
    if ext == ".csv":
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise RayTableError(f"ray table {path} cannot be read as UTF-8 text: {e}") from None
        lines = text.splitlines()
        header = lines[0].strip() if lines else ""
        if header != CSV_HEADER:
            raise RayTableError(f"ray table {path}: header must be {CSV_HEADER!r}, "
                                f"got {header[:60]!r}")
        rows = []
        for lineno, line in enumerate(lines[1:], 2):
            if not line.strip():
                continue
            cells = line.split(",")
            if len(cells) != 8:
                raise RayTableError(f"ray table {path} line {lineno}: rows must have 8 values, "
                                    f"got {len(cells)}")
            try:
                rows.append([float(c) for c in cells])
            except ValueError:
                raise RayTableError(f"ray table {path} line {lineno}: a value is not a "
                                    "number") from None
        a = np.array(rows, float).reshape(-1, 8)
        return {"pixels": a[:, :2], "origins": a[:, 2:5], "directions": a[:, 5:8]}
    raise RayTableError(f"ray table {path}: use a .npz or .csv file name")


_KINDS = ("central", "axial", "noncentral")


def _npz_problem(t: dict) -> str | None:
    """Why ``t`` (the arrays of an NPZ) is not a ray table (see the module docstring),
    or None."""
    def text(key):
        a = t.get(key)
        return a.item() if isinstance(a, np.ndarray) and a.shape == () and a.dtype.kind == "U" \
            else None

    def numeric(key, shape):
        a = t.get(key)
        if a is None:
            return f"missing entry {key!r}"
        if a.dtype.kind not in "fiu" or a.ndim != len(shape) or any(
                n is not None and m != n for m, n in zip(a.shape, shape)):
            want = "(" + ", ".join("N" if n is None else str(n) for n in shape) + ")"
            return f"{key} must be a numeric array of shape {want}, got {a.dtype} {a.shape}"
        return None

    for key in ("kind", "frame"):
        if key not in t:
            return f"missing entry {key!r}"
        if text(key) is None:
            return f"{key} must be a string"
    if text("kind") not in _KINDS:
        return f"kind must be one of {', '.join(_KINDS)}, got {text('kind')!r}"
    for key, shape in (("pixels", (None, 2)), ("origins", (None, 3)),
                       ("directions", (None, 3)), ("target_R", (None, 3, 3)),
                       ("target_t", (None, 3))):
        problem = numeric(key, shape)
        if problem:
            return problem
    ids = t.get("target_ids")
    if ids is None:
        return "missing entry 'target_ids'"
    if ids.ndim != 1 or (ids.dtype.kind not in "Uiu" and len(ids)):
        return f"target_ids must be a 1-D array of names, got {ids.dtype} {ids.shape}"
    if not len(t["pixels"]) == len(t["origins"]) == len(t["directions"]):
        return "pixels, origins and directions must have the same number of rows"
    if not len(t["target_R"]) == len(t["target_t"]) == len(ids):
        return "target_R, target_t and target_ids must have the same length"
    extra = {"central": (("center", (3,)),),
             "axial": (("axis_point", (3,)), ("axis_dir", (3,)))}.get(text("kind"), ())
    for key, shape in extra:
        problem = numeric(key, shape)
        if problem:
            return problem
    if ("origin_map" in t) != ("direction_map" in t):
        return "origin_map and direction_map come together"
    if "origin_map" in t:
        for key in ("origin_map", "direction_map"):
            problem = numeric(key, (None, None, 3))
            if problem:
                return problem
        if t["origin_map"].shape != t["direction_map"].shape:
            return "origin_map and direction_map must have the same shape"
    return None
