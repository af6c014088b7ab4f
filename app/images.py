"""Image files for display: read once, kept in a small cache, with thumbnails.

Display only (the detectors read their own copies in ``core``). Images are RGB
(H, W, 3) uint8; a file that cannot be read gives ``None``.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from pathlib import Path

import cv2
import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")


def image_files(folder) -> list[str]:
    """The image files of a folder, sorted by name."""
    return sorted(str(p) for p in Path(folder).iterdir()
                  if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)


class ImageCache:
    """Decoded images by path (thread-safe: export workers read through it too)."""

    def __init__(self, capacity: int = 48):
        self.capacity = capacity
        self._lock = threading.RLock()
        self._full: OrderedDict[str, np.ndarray | None] = OrderedDict()
        self._thumbs: dict[tuple[str, int], np.ndarray | None] = {}

    def get(self, path: str | None) -> np.ndarray | None:
        if not path:
            return None
        with self._lock:
            return self._get(path)

    def _get(self, path: str) -> np.ndarray | None:
        if path in self._full:
            self._full.move_to_end(path)
            return self._full[path]
        img = cv2.imread(path, cv2.IMREAD_COLOR)
        rgb = None if img is None else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        self._full[path] = rgb
        while len(self._full) > self.capacity:
            self._full.popitem(last=False)
        return rgb

    def thumb(self, path: str | None, width: int = 160) -> np.ndarray | None:
        if not path:
            return None
        with self._lock:
            return self._thumb(path, width)

    def _thumb(self, path: str, width: int) -> np.ndarray | None:
        key = (path, width)
        if key not in self._thumbs:
            img = self._get(path)
            if img is None:
                self._thumbs[key] = None
            else:
                s = width / img.shape[1]
                self._thumbs[key] = cv2.resize(img, (width, max(1, int(img.shape[0] * s))),
                                               interpolation=cv2.INTER_AREA)
        return self._thumbs[key]
