"""One module per ``raycal`` sub-command (see :mod:`app.cli`)."""
