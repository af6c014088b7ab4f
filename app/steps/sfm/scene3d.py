"""The 3D view of a reconstruction: points, each camera's frustum (central) or ray bundle
(non-central), the observation rays coloured by re-projection error, the point subsets.

    view = SfmView3D()                       # widgets.view3d.RayPoseView: GL or a still
    view.show_reconstruction(Recon3D(points=P, frusta=[(o, e), ...], labels=[...], ...))

Everything in the world frame (view 0's model frame), scene units. The viewer looks from
above and behind the cameras at the points (y is down in the model frames).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from PySide6.QtGui import QPixmap

from widgets.thumbnails import to_qimage
from widgets.view3d import RayPoseView, Scene

CAMERA_RGB = [(1.0, 0.69, 0.13), (0.31, 0.67, 1.0), (0.9, 0.35, 0.75), (0.4, 0.85, 0.45)]
SUBSET_RGB = {"A": (0.95, 0.3, 0.3), "B": (0.3, 0.9, 0.4)}
MAX_RAYS = 600      # observation rays drawn at most (evenly sampled)


@dataclass
class Recon3D:
    """points (P, 3); frusta: per view (origins (K, 3), ends (K, 3)) or None; labels and
    positions (V, 3): one per view; rays: (starts (M, 3), ends (M, 3), error px (M,));
    subsets: name → (K, 3) points drawn larger in their colour."""

    points: np.ndarray
    frusta: list
    labels: list
    positions: np.ndarray
    rays: tuple
    subsets: dict = field(default_factory=dict)


def _lines(a: np.ndarray, b: np.ndarray):
    import pyvista as pv
    n = len(a)
    cells = np.column_stack([np.full(n, 2), np.arange(n), n + np.arange(n)]).ravel()
    return pv.PolyData(np.vstack([a, b]), lines=cells)


def _add_cameras(plotter, r: Recon3D) -> None:
    import pyvista as pv
    for v, fr in enumerate(r.frusta):
        if fr is None:
            continue
        o, e = fr
        color = CAMERA_RGB[v % len(CAMERA_RGB)]
        plotter.add_mesh(_lines(o, e), color=color, line_width=2)
        n = len(e)
        rim = pv.PolyData(e, lines=np.concatenate([[n + 1], np.arange(n), [0]]))
        plotter.add_mesh(rim, color=color, line_width=2)
    ok = np.isfinite(r.positions).all(1)
    if ok.any():
        plotter.add_point_labels(r.positions[ok], [lb for lb, k in zip(r.labels, ok) if k],
                                 font_size=11, text_color="white", shape_opacity=0.0,
                                 show_points=False, always_visible=True)


def populate(plotter, r: Recon3D) -> None:
    """Draw ``r`` on a pyvista plotter (cleared by the caller)."""
    import pyvista as pv
    plotter.set_background((0.11, 0.12, 0.14))
    if len(r.points):
        plotter.add_mesh(pv.PolyData(r.points), color=(0.85, 0.87, 0.92), point_size=5,
                         render_points_as_spheres=True)
    for name, pts in r.subsets.items():
        if len(pts):
            plotter.add_mesh(pv.PolyData(pts), color=SUBSET_RGB.get(name, (1, 1, 1)),
                             point_size=9, render_points_as_spheres=True)
    starts, ends, vals = r.rays
    ok = np.isfinite(starts).all(1) & np.isfinite(ends).all(1)
    pick = np.flatnonzero(ok)
    pick = pick[np.linspace(0, len(pick) - 1, min(len(pick), MAX_RAYS)).astype(int)] if len(pick) else pick
    if len(pick):
        mesh = _lines(starts[pick], ends[pick])
        v = np.nan_to_num(np.asarray(vals, float)[pick])
        mesh.cell_data["re-projection error (px)"] = v
        plotter.add_mesh(mesh, scalars="re-projection error (px)", cmap="viridis", line_width=1,
                         opacity=0.35, clim=(0, max(float(np.percentile(v, 95)), 1e-6)),
                         scalar_bar_args={"title": "re-projection error (px)", "color": "white"})
    _add_cameras(plotter, r)
    plotter.add_axes(color="white")
    plotter.reset_camera()
    if len(r.points) and np.isfinite(r.positions).all(1).any():
        focus = r.points.mean(0)
        eye = np.nanmean(r.positions, 0)
        back = eye - focus
        up = np.array([0.0, -1.0, 0.0])      # the model frames' y points down
        pos = focus + 1.4 * back + 1.1 * np.linalg.norm(back) * up
        plotter.camera_position = [tuple(pos), tuple(focus), tuple(up)]
        plotter.reset_camera()        # keeps the direction, fits everything


class SfmView3D(RayPoseView):
    """:class:`widgets.view3d.RayPoseView` drawing a :class:`Recon3D` (interactive with
    OpenGL, a still render without)."""

    def show_reconstruction(self, r: Recon3D | None) -> None:
        if r is None:
            self.set_scene(Scene())
            return
        if self.plotter is not None:
            self.plotter.clear()
            populate(self.plotter, r)
            self.plotter.render()
            return
        import pyvista as pv
        w, h = max(self.still.width(), 480), max(self.still.height(), 360)
        plotter = pv.Plotter(off_screen=True, window_size=[w, h])
        try:
            populate(plotter, r)
            self.last_image = np.asarray(plotter.screenshot(return_img=True))
        except Exception as e:  # noqa: BLE001 (a broken VTK must not take the window down)
            self.still.setText(f"3D rendering is unavailable here ({type(e).__name__}: {e})")
            return
        finally:
            plotter.close()
        self.still.setPixmap(QPixmap.fromImage(to_qimage(self.last_image)))
