"""Raycal's bundled files — icons, the style sheet, the demo — shipped as package data.

Every part of the application finds them through :func:`path` (``importlib.resources``),
so they are found alike in the source tree, an installed wheel and a desktop bundle.
"""
from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def path(*parts: str) -> Path:
    """The bundled file or folder ``parts`` (e.g. ``path("icons", "raycal.svg")``) on disk.

    Raises ``FileNotFoundError`` when the package is not installed as plain files
    (a zipped install), since images and the demo are read by path.
    """
    root = files(__name__)
    if not isinstance(root, Path):
        raise FileNotFoundError(f"the Raycal resources are not plain files ({root!r}): "
                                "install Raycal unzipped")
    return root.joinpath(*parts)
