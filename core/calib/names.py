"""The model names the calibration offers, importable without loading any solver
(the command line builds its parsers from them)."""

PARAMETRIC_MODELS = ("pinhole", "fisheye", "unified")
SMOOTH_MODELS = ("spline-central",)
#: the smooth line fields (core.calib.spline_axial)
SMOOTH_LINE_MODELS = ("spline-axial", "spline-noncentral")
GENERIC_MODELS = ("generic-central", "generic-axial", "generic-noncentral")
#: every model, simplest first (the order used to break near-ties)
MODELS = PARAMETRIC_MODELS + SMOOTH_MODELS + SMOOTH_LINE_MODELS + GENERIC_MODELS
