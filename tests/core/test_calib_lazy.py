"""core.calib loads its solvers on first use: a parametric calibration and its report
import no linear solver of the generic pipeline, nor numpy.ma (the command line's start)."""
import subprocess
import sys

import numpy as np

from core.calib.result import _quantile

CHECK = """
import sys
import cv2, numpy as np
from core.calib.compare import calibrate, model_report
from core.matches import ImageMatches, MatchSet
from core.models import PinholeModel
cam = PinholeModel(fx=500.0, fy=505.0, cx=320.0, cy=240.0, k1=-0.1, k2=0.02, image_size=(640, 480))
g = np.stack(np.meshgrid(np.arange(7.0), np.arange(5.0)), -1).reshape(-1, 2) * 0.1 - [0.3, 0.2]
X = np.column_stack([g, np.zeros(len(g))])
ms = MatchSet(target="sim", image_size=cam.image_size)
for k in range(6):
    R = cv2.Rodrigues(np.array([0.3 * np.cos(k), 0.3 * np.sin(k), 0.1 * k]))[0]
    q = cam.project(X @ R.T + [0.05 * k - 0.1, 0.02 * k, 1.2 + 0.1 * k])
    ms.add_image(ImageMatches.new(f"g{k}", q, np.arange(len(X)), X))
model_report("pinhole", calibrate(ms, "pinhole"), None)
print(sorted(m for m in sys.modules if m.startswith("core.calib.linear_") or m == "numpy.ma"))
"""


def test_a_parametric_fit_and_report_load_no_linear_solver_nor_numpy_ma():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_ransac_is_the_function_even_after_its_submodule_was_imported():
    check = ("import core.calib.ransac as m, core.calib; from core.calib import ransac; "
             "print(callable(ransac), ransac is sys.modules['core.calib.ransac'].ransac)")
    out = subprocess.run([sys.executable, "-c", "import sys; " + check], capture_output=True,
                         text=True, check=True)
    assert out.stdout.split() == ["True", "True"]


def test_report_quantiles_are_numpys():
    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 10, 701):
        e = rng.gamma(2.0, size=n)
        for q in (0.5, 0.95):
            assert abs(_quantile(e, q) - np.quantile(e, q)) <= 1e-12 * max(1.0, e.max())
    assert np.isnan(_quantile(np.array([1.0, np.nan, 2.0]), 0.5))
