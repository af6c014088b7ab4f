"""Reading calibration images into 8-bit grey arrays, with a reason when it fails.

    gray, reason = load_gray("img.png")   # (H, W) uint8, "" — or None, "empty file"

Files are decoded from their bytes (so any path works), 16-bit and colour images
are reduced to 8-bit grey. A JPEG without its end-of-image marker or a PNG
without its IEND chunk is reported as truncated rather than half-decoded.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from core.errors import RaycalError


class ImageError(RaycalError):
    """An array that is not an image (one-line reason)."""

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm", ".pnm",
                  ".webp", ".jp2", ".exr", ".hdr")


def to_gray8(img: np.ndarray) -> np.ndarray:
    """(H, W) or (H, W, C) array (uint8, uint16 or float in [0, 1]) → (H, W) uint8."""
    a = np.asarray(img)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    elif a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(np.ascontiguousarray(a[:, :, :3]).astype(
            a.dtype if a.dtype in (np.uint8, np.uint16) else np.float32), cv2.COLOR_BGR2GRAY)
    if a.ndim != 2:
        raise ImageError(f"an image must be (H, W) or (H, W, 1|3|4), got shape {np.shape(img)}")
    if a.dtype == np.uint8:
        return np.ascontiguousarray(a)
    if a.dtype == np.uint16:
        a = a / 257.0
    elif a.dtype.kind == "f":
        a = np.nan_to_num(a.astype(np.float64)) * 255.0
    return np.clip(a, 0, 255).round().astype(np.uint8)


def truncation(data: bytes) -> str:
    """A reason if ``data`` is a JPEG or PNG cut short, else ""."""
    if data[:3] == b"\xff\xd8\xff":
        if b"\xff\xd9" not in data[-4096:].rstrip(b"\x00"):
            return "truncated JPEG file (no end-of-image marker)"
    elif data[:8] == b"\x89PNG\r\n\x1a\n":
        if b"IEND" not in data[-64:]:
            return "truncated PNG file (no IEND chunk)"
    return ""


def load_gray(source) -> tuple[np.ndarray | None, str]:
    """(gray (H, W) uint8, "") or (None, reason) for a path or an array."""
    if isinstance(source, np.ndarray):
        try:
            return to_gray8(source), ""
        except ImageError as e:
            return None, str(e)
    path = Path(source)
    if not path.exists():
        return None, "file not found"
    if path.is_dir():
        return None, "is a folder, not an image"
    try:
        data = path.read_bytes()
    except OSError as e:
        return None, f"cannot read file: {e.strerror or e}"
    if not data:
        return None, "empty file"
    cut = truncation(data)
    if cut:
        return None, cut
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH)
    if img is None:
        return None, "not an image OpenCV can decode (unknown format or corrupt data)"
    return to_gray8(img), ""
