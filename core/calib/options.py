"""Options of a generic calibration run (:func:`core.calib.chain.calibrate_generic`).

One frozen value replaces the keywords threaded through the pipeline's stages.

Synopsis::

    opts = ChainOptions(image_size=(640, 480), flips=("img3",))
    opts.exclude        # tuple of image ids left out
"""
from __future__ import annotations

from dataclasses import dataclass

KINDS = ("central", "axial", "noncentral")


@dataclass(frozen=True)
class ChainOptions:
    """How one generic calibration runs.

    image_size: (w, h) px, or None for the match set's own;
    reference: image id of the reference grid (the model frame "grid:0"), or None for
    the suggested one (:func:`core.calib.overlap.suggest_reference`);
    exclude: image ids left out (the GUI's "remove a grid and re-run");
    bundle: run bundle adjustment during the chain and at the end;
    robust: RANSAC poses, robust loss and outlier rejection;
    pixel_mode: "auto" | "exact" | "interpolate" (:func:`core.calib.pixels.build_pixel_table`);
    flips: image ids whose side is flipped after the automatic same-half-ray choice
    (central chaining, planar grids; :mod:`core.calib.sides`);
    mirror: planar data's mirror convention — False: camera on the +z side of the
    reference grid, True: on its −z side.
    """

    image_size: tuple[int, int] | None = None
    reference: str | None = None
    exclude: tuple[str, ...] = ()
    bundle: bool = True
    robust: bool = True
    pixel_mode: str = "auto"
    flips: tuple[str, ...] = ()
    mirror: bool = False
