"""The model names the calibration offers, importable without loading any solver
(the command line builds its parsers from them)."""

PARAMETRIC_MODELS = ("pinhole", "fisheye", "unified")
GENERIC_MODELS = ("generic-central", "generic-axial", "generic-noncentral")
#: every model, simplest first (the order used to break near-ties)
MODELS = PARAMETRIC_MODELS + GENERIC_MODELS
