"""A 3D view (pyvista) of target poses and the ray bundle, coloured by residual.

    view = RayPoseView()
    view.set_scene(Scene(grids=[corners_in_model_frame, ...], labels=[...],
                         ray_starts=o, ray_ends=x, ray_values=residuals_px))

It embeds an interactive ``pyvistaqt.QtInteractor`` when an OpenGL context can be
had. Where none can (a headless session, ``QT_QPA_PLATFORM=offscreen``, or
``RAYCAL_NO_GL=1``) it renders the same scene off screen and shows it as an image,
with a note saying so — it never crashes for lack of OpenGL.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QPixmap
from PySide6.QtWidgets import QLabel, QSizePolicy, QVBoxLayout, QWidget

from widgets.thumbnails import to_qimage


@dataclass
class Scene:
    """What the view shows, all in the model frame (target units).

    grids: per pose, the target points (M_k, 3) mapped into the model frame;
    labels: one name per grid; highlight: indices of grids drawn in the accent colour;
    ray_starts / ray_ends: (N, 3) segment ends (ray origin → observed target point);
    ray_values: (N,) residual (px) used for colour; center: (3,) or None (central
    models); axis: ((3,) point, (3,) unit direction) or None (axial models);
    frustum: ((K, 3) origins, (K, 3) ends) of the rays through the edge of the
    calibrated area, drawn as a camera frustum, and optionally a third item, the (2, 3)
    segment of the viewing direction (or None); or None; camera: (position, focal point,
    view-up) (3,) each of the viewer, or None for pyvista's default view of everything.
    """

    grids: list = field(default_factory=list)
    labels: list = field(default_factory=list)
    highlight: set = field(default_factory=set)
    ray_starts: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ray_ends: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ray_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    center: np.ndarray | None = None
    axis: tuple | None = None
    frustum: tuple | None = None
    camera: tuple | None = None

    def grid_centres(self) -> np.ndarray:
        """(K, 3) mean point of each grid (NaN for an empty one)."""
        out = np.full((len(self.grids), 3), np.nan)
        for k, g in enumerate(self.grids):
            g = np.asarray(g, float).reshape(-1, 3)
            g = g[np.isfinite(g).all(1)]
            if len(g):
                out[k] = g.mean(axis=0)
        return out


def gl_available() -> tuple[bool, str]:
    """(usable, reason): can an interactive OpenGL view be created here?"""
    if os.environ.get("RAYCAL_NO_GL"):
        return False, "RAYCAL_NO_GL is set"
    platform = os.environ.get("QT_QPA_PLATFORM", "")
    if platform in ("offscreen", "minimal", "vnc"):
        return False, f"the Qt platform '{platform}' has no OpenGL"
    from PySide6.QtGui import QGuiApplication, QOffscreenSurface, QOpenGLContext
    app = QGuiApplication.instance()
    if app is None or app.platformName() in ("offscreen", "minimal"):
        return False, "no window system"
    ctx = QOpenGLContext()
    if not ctx.create():
        return False, "no OpenGL context could be created"
    surf = QOffscreenSurface()
    surf.create()
    ok = ctx.makeCurrent(surf)
    if ok:
        ctx.doneCurrent()
    return (True, "") if ok else (False, "the OpenGL context cannot be made current")


def _populate(plotter, scene: Scene) -> None:
    import pyvista as pv

    plotter.set_background((0.11, 0.12, 0.14))
    for k, pts in enumerate(scene.grids):
        pts = np.asarray(pts, float).reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(1)]
        if len(pts) == 0:
            continue
        color = (1.0, 0.69, 0.13) if k in scene.highlight else (0.75, 0.78, 0.85)
        plotter.add_mesh(pv.PolyData(pts), color=color, point_size=4,
                         render_points_as_spheres=True)
        if len(pts) >= 3:
            try:
                hull = pv.PolyData(pts).delaunay_2d()
                plotter.add_mesh(hull, color=color, opacity=0.25)
            except (RuntimeError, ValueError):
                pass
        if k < len(scene.labels) and str(scene.labels[k]):
            plotter.add_point_labels(pts.mean(0, keepdims=True), [str(scene.labels[k])],
                                     font_size=10, text_color="white", shape_opacity=0.0,
                                     show_points=False, always_visible=True)
    a, b = np.asarray(scene.ray_starts, float), np.asarray(scene.ray_ends, float)
    ok = np.isfinite(a).all(1) & np.isfinite(b).all(1) if len(a) else np.zeros(0, bool)
    if ok.any():
        a, b = a[ok], b[ok]
        vals = np.asarray(scene.ray_values, float)[ok]
        n = len(a)
        pts = np.empty((2 * n, 3))
        pts[0::2], pts[1::2] = a, b
        lines = np.column_stack([np.full(n, 2), 2 * np.arange(n), 2 * np.arange(n) + 1]).ravel()
        mesh = pv.PolyData(pts, lines=lines)
        mesh.cell_data["residual (px)"] = np.nan_to_num(vals)
        hi = float(np.percentile(vals[np.isfinite(vals)], 95)) if np.isfinite(vals).any() else 1.0
        plotter.add_mesh(mesh, scalars="residual (px)", cmap="viridis", line_width=1,
                         clim=(0, max(hi, 1e-6)), opacity=0.6,
                         scalar_bar_args={"title": "residual (px)", "color": "white"})
    if scene.center is not None and np.isfinite(scene.center).all():
        plotter.add_mesh(pv.Sphere(radius=_scale(scene) * 0.015, center=scene.center),
                         color=(0.9, 0.3, 0.3))
    if scene.axis is not None:
        p, d = (np.asarray(x, float) for x in scene.axis)
        if np.isfinite(p).all() and np.isfinite(d).all():
            h = _scale(scene)
            plotter.add_mesh(pv.Line(p - h * d, p + h * d), color=(0.9, 0.3, 0.3), line_width=3)
    _add_frustum(plotter, scene)
    plotter.add_axes(color="white")
    plotter.reset_camera()
    if scene.camera is not None:
        plotter.camera_position = [tuple(map(float, v)) for v in scene.camera]
        plotter.reset_camera_clipping_range()


def _add_frustum(plotter, scene: Scene) -> None:
    """The rays through the calibrated area's edge and their far outline in red, the
    viewing direction in orange."""
    import pyvista as pv

    if scene.frustum is None or not len(scene.frustum[0]):
        return
    if len(scene.frustum) > 2 and scene.frustum[2] is not None:
        a, b = np.asarray(scene.frustum[2], float)
        plotter.add_mesh(pv.Line(a, b), color=(1.0, 0.69, 0.13), line_width=4)
    o, e = (np.asarray(x, float) for x in scene.frustum[:2])
    n = len(o)
    pts = np.vstack([o, e])
    rays = np.column_stack([np.full(n, 2), np.arange(n), n + np.arange(n)]).ravel()
    rim = np.concatenate([[n + 1], n + np.arange(n), [n]])
    plotter.add_mesh(pv.PolyData(pts, lines=np.concatenate([rays, rim])), color=(0.95, 0.35, 0.3),
                     line_width=2)


def display_points(plotter, points: np.ndarray) -> np.ndarray:
    """(N, 2) window pixels (x right, y down) of world points (N, 3) in ``plotter``'s view."""
    ren = plotter.renderer
    h = plotter.window_size[1]
    out = np.full((len(points), 2), np.nan)
    for k, X in enumerate(np.asarray(points, float)):
        if np.isfinite(X).all():
            ren.SetWorldPoint(*X, 1.0)
            ren.WorldToDisplay()
            x, y, _z = ren.GetDisplayPoint()
            out[k] = (x, h - y)
    return out


def _scale(scene: Scene) -> float:
    pts = [np.asarray(g, float).reshape(-1, 3) for g in scene.grids if len(g)]
    if not pts:
        return 1.0
    allp = np.vstack(pts)
    allp = allp[np.isfinite(allp).all(1)]
    return float(np.ptp(allp, axis=0).max()) if len(allp) else 1.0


def render_offscreen(scene: Scene, size=(900, 640)) -> tuple[np.ndarray, np.ndarray]:
    """(RGB image (H, W, 3) uint8 of ``scene`` rendered without a window, (K, 2) image
    pixels of its grids' centres)."""
    import pyvista as pv

    plotter = pv.Plotter(off_screen=True, window_size=list(size))
    try:
        _populate(plotter, scene)
        img = np.asarray(plotter.screenshot(return_img=True))
        return img, display_points(plotter, scene.grid_centres())
    finally:
        plotter.close()


class RayPoseView(QWidget):
    """Interactive 3D view when OpenGL is there, an off-screen still with a note otherwise.

    Signal ``grid_clicked(index)``: a click landed nearest to that grid's centre (within
    ``PICK_PX`` window pixels): a click on the still, a double click in the interactive
    view (there a left press starts a rotation)."""

    grid_clicked = Signal(int)
    PICK_PX = 40

    def __init__(self, parent=None, interactive: bool | None = None):
        super().__init__(parent)
        lay = QVBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.note = QLabel()
        self.note.setObjectName("note")
        self.note.setWordWrap(True)
        lay.addWidget(self.note)
        self.scene = Scene()
        self.plotter = None
        self.still: QLabel | None = None
        ok, reason = gl_available() if interactive is None else (interactive, "disabled")
        if ok:
            try:
                from pyvistaqt import QtInteractor
                self.plotter = QtInteractor(self)
                lay.addWidget(self.plotter.interactor, 1)
                self.note.hide()
            except Exception as e:  # any failure to get a GL window → the still image
                ok, reason = False, f"the interactive 3D view failed to start ({type(e).__name__})"
        if not ok:
            self.mode = "still"
            self.note.setText(f"3D view shown as a still render: {reason}. "
                              "Open Raycal on a desktop with OpenGL to rotate it.")
            self.still = QLabel()
            self.still.setAlignment(Qt.AlignmentFlag.AlignCenter)
            self.still.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Ignored)
            self.still.setMinimumSize(200, 150)
            self.still.mousePressEvent = self._still_clicked
            lay.addWidget(self.still, 1)
        else:
            self.mode = "interactive"
        self.last_image: np.ndarray | None = None
        self.grid_px = np.zeros((0, 2))   # still mode: the grids' centres in the image
        if self.plotter is not None:
            self.plotter.track_click_position(self._picked, side="left", double=True)

    def set_scene(self, scene: Scene) -> None:
        self.scene = scene
        if self.plotter is not None:
            self.plotter.clear()
            _populate(self.plotter, scene)
            self.plotter.render()
            return
        w, h = max(self.still.width(), 480), max(self.still.height(), 360)
        try:
            self.last_image, self.grid_px = render_offscreen(scene, size=(w, h))
        except Exception as e:  # a broken VTK install must not take the window down
            self.still.setText(f"3D rendering is unavailable here ({type(e).__name__}: {e})")
            return
        self.still.setPixmap(QPixmap.fromImage(to_qimage(self.last_image)))

    def nearest_grid(self, xy, centres_px: np.ndarray) -> int | None:
        """The grid whose centre (window px) is nearest ``xy``, within PICK_PX; None else."""
        if not len(centres_px) or not np.isfinite(centres_px).any():
            return None
        dist = np.linalg.norm(np.nan_to_num(centres_px, nan=1e9) - np.asarray(xy, float), axis=1)
        k = int(np.argmin(dist))
        return k if dist[k] <= self.PICK_PX else None

    def still_position(self, k: int):
        """The label position (QPoint) of grid ``k``'s centre on the still render."""
        from PySide6.QtCore import QPoint
        pm = self.still.pixmap()
        dx, dy = (self.still.width() - pm.width()) / 2, (self.still.height() - pm.height()) / 2
        x, y = self.grid_px[k]
        return QPoint(int(round(x + dx)), int(round(y + dy)))

    def _still_clicked(self, ev) -> None:
        pm = self.still.pixmap()
        if pm is None or pm.isNull():
            return
        dx, dy = (self.still.width() - pm.width()) / 2, (self.still.height() - pm.height()) / 2
        k = self.nearest_grid((ev.position().x() - dx, ev.position().y() - dy), self.grid_px)
        if k is not None:
            self.grid_clicked.emit(k)

    def _picked(self, world) -> None:
        """Interactive mode: the clicked world point, compared in window pixels."""
        centres = display_points(self.plotter, self.scene.grid_centres())
        k = self.nearest_grid(display_points(self.plotter, np.asarray([world]))[0], centres)
        if k is not None:
            self.grid_clicked.emit(k)

    def close_view(self) -> None:
        if self.plotter is not None:
            self.plotter.close()
            self.plotter = None
