"""The calibration experiments of the generic-imaging thesis (docs/algorithms.md §12),
rerun on the simulator: one module per experiment, run by ``benchmarks/thesis_experiments.py``.

Each experiment E1–E7, E11, E12 runs its "synthetic analogue" (docs/algorithms.md §12)
and returns a :class:`~thesis.common.Section`: markdown tables with the thesis's figure
beside ours (same metric, same units; "% scene" is percent of the largest distance
between calibration-grid points) and the noise-free exactness checks. E8–E10 (generic
SfM and self-calibration) are not built yet.

Noise: Gaussian, on the grid coordinates of the per-pixel matches, σ given in each
section's setup line as a fraction of the grid pitch (pitch = 1 target unit).

Modules: :mod:`.common` (report section, geometry helpers, dense observations),
:mod:`.baseline` (rig scenes, per-camera plane-based baseline of E1/E4), :mod:`.chain`
(many-grid scenes of E5–E7), and ``e01_rig`` … ``e12_interpolation``.
"""
