"""A parametric calibration loads neither scipy nor the generic models (each costs a
process start about half a second: #20's command-line time)."""
import subprocess
import sys


CHECK = r"""
import sys
import numpy as np
from core.calib.compare import calibrate
from core.matches import ImageMatches, MatchSet
from core.models import PinholeModel, model_from_dict

cam = PinholeModel(fx=500.0, fy=500.0, cx=320.0, cy=240.0, image_size=(640, 480))
u, v = np.meshgrid(np.arange(8) * 0.05, np.arange(6) * 0.05)
X = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], 1)
ms = MatchSet(target="t", image_size=(640, 480))
for k, (a, b) in enumerate([(0.3, 0.1), (-0.2, 0.3), (0.1, -0.35), (0.4, 0.4)]):
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    R = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]]) @ np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    q = cam.project(X @ R.T + [-0.17, -0.12, 0.8])
    ms.add_image(ImageMatches.new(f"g{k}", q, np.arange(len(X)), X))
cal = calibrate(ms, "pinhole")
assert cal.rms_px() < 1e-6, cal.rms_px()
model_from_dict(cal.model.to_dict())
heavy = sorted(m for m in sys.modules if m.startswith(("scipy", "core.models.generic",
                                                       "core.models.spline", "core.calib.chain")))
print(" ".join(heavy))
"""


def test_a_pinhole_calibration_imports_no_scipy_and_no_generic_model():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True, check=True)
    assert out.stdout.split() == [], out.stdout


def test_generic_models_load_on_first_use():
    out = subprocess.run([sys.executable, "-c", "import core.models as m, sys\n"
                          "from core.models import model_from_dict\n"
                          "assert 'core.models.generic' not in sys.modules\n"
                          "print(m.GenericModel.name, 'generic' in m.registered_models())\n"
                          "try:\n    model_from_dict({'model': 'spline-central'})\n"
                          "except Exception as e:\n    print(type(e).__name__)\n"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["generic", "True", "ModelError"], out.stdout + out.stderr
