"""The ``raycal`` command line.

Each sub-command lives in its own module under :mod:`app.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func=run`` where
``run(args) -> int``. A user mistake raises :class:`UserError`: it is printed as one
line on stderr and the exit code is 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from app import __version__

# Sub-command modules, in the order of the pipeline. Importing them must not import Qt.
COMMANDS = (
    "gui", "simulate", "detect", "import_matches", "calibrate", "compare", "export",
    "undistort", "epipolar", "selfcal", "sfm",
)


class UserError(Exception):
    """Bad input from the user: a one-line reason, exit code 2."""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every command, or of command ``only`` alone (a command's run does not
    pay for importing the others)."""
    parser = argparse.ArgumentParser(
        prog="raycal", description="Calibrate any camera with generic imaging models.")
    parser.add_argument("--version", action="version", version=f"raycal {__version__}")
    parser.add_argument("--self-test", action="store_true",
                        help="check this installation (offscreen window, a simulated "
                             "calibration, a perspective view) and exit 0, or 1 naming the failure")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    one = (only or "").replace("-", "_")            # import-matches: app.commands.import_matches
    for name in COMMANDS if one not in COMMANDS else (one,):
        try:
            mod = importlib.import_module(f"app.commands.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"app.commands.{name}":
                raise
            continue  # a command not built yet is simply not offered
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # the command named (the first word that is not an option), or every one: for the
    # list in --help, a bare ``raycal`` (gui) and the error naming the choices
    named = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(named)
    args = parser.parse_args(argv)
    if args.self_test:
        from app.selftest import run

        return run()
    if args.command is None:  # bare `raycal` opens the workbench (its welcome page)
        args = parser.parse_args(["gui"])
    try:
        return int(args.func(args) or 0)
    except UserError as e:
        print(f"raycal {args.command}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"raycal {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # ``python -m app.cli``: run the imported module's main, so that the commands'
    # ``from app.cli import UserError`` is the class this main catches (not a copy
    # belonging to ``__main__``, which would turn every user error into a traceback)
    from app.cli import main as _main

    sys.exit(_main())
