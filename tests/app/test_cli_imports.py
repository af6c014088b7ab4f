"""The command line's start stays light: building its parsers loads no GUI library and
no solver (the workbench's and the calibration's imports wait for the command)."""
import subprocess
import sys

CHECK = ("import sys, app.cli; app.cli.build_parser(); "
         "heavy = sorted(m for m in sys.modules if m.split('.')[0] in "
         "('PySide6', 'pyvista', 'pyqtgraph', 'pyvistaqt') or m in "
         "('scipy.optimize', 'core.calib.compare', 'core.calib.chain')); print(heavy)")


def test_building_the_parsers_imports_no_gui_and_no_solver():
    out = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"
