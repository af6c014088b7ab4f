"""The desktop bundle's entry point: the ``raycal`` command line (no arguments: the workbench).

``freeze_support`` first: parallel detection starts worker processes by "spawn", and in
a frozen bundle each worker re-runs this executable, which must then act as the worker.
"""
import multiprocessing
import sys

if __name__ == "__main__":
    multiprocessing.freeze_support()
    from app.cli import main

    sys.exit(main())
