"""The Raycal application: main window, pipeline steps, sessions, jobs and the command line."""
