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


def test_a_command_builds_only_its_own_parser_and_help_lists_every_command():
    check = ("import sys, app.cli; app.cli.build_parser('calibrate'); "
             "print(sorted(m for m in sys.modules if m.startswith('app.commands.')))")
    out = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "['app.commands.calibrate', 'app.commands.common']"
    import app.cli

    listing = app.cli.build_parser().format_help()
    assert all(name.replace("_", "-") in listing for name in app.cli.COMMANDS)
    # a mistyped command still gets argparse's error naming the choices
    out = subprocess.run([sys.executable, "-m", "app.cli", "calibrat"], capture_output=True,
                         text=True)
    assert out.returncode == 2 and "choose from" in out.stderr and "calibrate" in out.stderr


def test_a_fit_without_cross_validation_loads_no_process_pool():
    check = ("import sys, core.calib.compare; "
             "print(sorted(m for m in sys.modules if m in ('core.pool', 'multiprocessing', "
             "'concurrent.futures')))")
    out = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
