"""Raycal's calibration library: generic imaging models and their parametric special cases.

Pure numpy / scipy / OpenCV; never imports Qt. Modules follow the pipeline:
``core.models`` → ``core.sim`` → ``core.targets`` / ``core.matches`` → ``core.calib``
→ ``core.synth`` → ``core.io``; ``core.epipolar`` for mixed-camera geometry.
"""
__version__ = "0.1.0"
