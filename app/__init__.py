"""The Raycal application: main window, pipeline steps, sessions, jobs and the command line."""

__version__ = "0.1.0"  # the one place: pyproject.toml reads it (dynamic version)
