"""Reusable Qt views for Raycal (image view with overlays, residual plots, 3D view, …)."""
