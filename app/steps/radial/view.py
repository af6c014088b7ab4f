"""View of the radially symmetric self-calibration step: widgets only.

Left: the reference image with the distortion circles, each circle's matches (RANSAC
inliers green, outliers red) and the distortion centre (drag it to re-calibrate there).
Right: the centre-search heat map, K's singular values (rank verdict) and the profile:
central, the ray angle θ(r̆) from the axis in degrees (any angle, beyond 90° included,
up to the central gauge); non-central, the cone radius r(r̆) and vertex d(r̆).
"""
from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QCheckBox, QComboBox, QGridLayout, QHBoxLayout, QLabel, QPushButton, QVBoxLayout

from app.steps.base import StepPage
from app.steps.radial.presenter import RadialPresenter
from widgets.image_view import ImageCanvas
from widgets.plots import SpectrumPlot
from widgets.run_control import RunControl

BG = (24, 26, 30)


def _plot(title: str, left: str, bottom: str) -> pg.PlotWidget:
    w = pg.PlotWidget(background=BG)
    w.setTitle(title, color="#c8ccd4", size="10pt")
    w.setLabel("left", left)
    w.setLabel("bottom", bottom)
    w.showGrid(x=True, y=True, alpha=0.25)
    w.setMenuEnabled(False)
    return w


class RadialPage(StepPage):
    key = "radial"
    title = "Radial self-calibration"

    def __init__(self, ctx, parent=None):
        super().__init__(ctx, parent)
        self.presenter = RadialPresenter(ctx, self)
        lay = QVBoxLayout(self.content)
        bar = QHBoxLayout()
        self.kind = QComboBox()
        self.kind.addItems(["central", "noncentral"])
        self.refine = QCheckBox("refine jointly")
        self.refine.setChecked(self.presenter.refine)
        self.refine.setToolTip("Central: after the factorisation, fit the distortion centre, a smooth "
                               "profile and each pair's plane homography on every match (best on "
                               "sparse, interpolated matches such as chessboard corners)")
        self.run_control = RunControl("Self-calibrate", fmt="{message} %p%")
        self.run_control.progress.setMinimumWidth(280)
        self.demo_button = QPushButton("Load simulated demo")
        self.source = QLabel()
        for w in (QLabel("model"), self.kind, self.refine, self.run_control, self.demo_button, self.source):
            bar.addWidget(w)
        bar.addStretch(1)
        lay.addLayout(bar)
        self.summary = QLabel()
        self.summary.setWordWrap(True)
        lay.addWidget(self.summary)
        grid = QGridLayout()
        self.canvas = ImageCanvas()
        self.scatter_in = pg.ScatterPlotItem(size=7, pen=pg.mkPen((20, 60, 20)), brush=(110, 240, 120))
        self.scatter_out = pg.ScatterPlotItem(size=8, pen=pg.mkPen((60, 10, 10)), brush=(250, 70, 60))
        self.canvas.vb.addItem(self.scatter_in)
        self.canvas.vb.addItem(self.scatter_out)
        self.centre = pg.TargetItem(movable=True, size=16, pen=pg.mkPen((255, 210, 60), width=2))
        self.centre.hide()
        self.canvas.vb.addItem(self.centre)
        self.heat = _plot("distortion-centre search (score px)", "v (px)", "u (px)")
        self.heat.getViewBox().invertY(True)
        self.heat_img = pg.ImageItem(axisOrder="row-major")
        self.heat_img.setColorMap(pg.colormap.get("viridis"))
        self.heat.addItem(self.heat_img)
        self.heat_best = pg.ScatterPlotItem(size=10, pen=pg.mkPen("w", width=2), brush=None, symbol="+")
        self.heat.addItem(self.heat_best)
        self.spectrum = SpectrumPlot()
        self.spectrum.setTitle("singular values of K", color="#c8ccd4", size="10pt")
        self.verdict = QLabel()
        self.profile = _plot("ray profile", "θ (ray angle from the axis, deg)", "r̆ (image radius, px)")
        self.profile.addLegend()
        grid.addWidget(self.canvas, 0, 0, 3, 1)
        grid.addWidget(self.heat, 0, 1)
        grid.addWidget(self.spectrum, 1, 1)
        grid.addWidget(self.profile, 2, 1)
        grid.addWidget(self.verdict, 3, 1)
        grid.setColumnStretch(0, 3)
        grid.setColumnStretch(1, 2)
        lay.addLayout(grid, 1)

        p = self.presenter
        self.kind.currentTextChanged.connect(p.set_kind)
        self.refine.toggled.connect(p.set_refine)
        self.run_control.run_clicked.connect(p.run)
        self.run_control.bind(p.control)
        self.demo_button.clicked.connect(p.load_demo)
        self.centre.sigPositionChangeFinished.connect(self._centre_dragged)
        p.changed.connect(self.refresh)
        p.control.busy_changed.connect(self._busy)
        p.control.failed.connect(lambda m: self.summary.setText(f"Self-calibration failed: {m}"))
        p.control.cancelled.connect(lambda: self.summary.setText("Self-calibration cancelled."))
        ctx.state.matches_changed.connect(self._state_changed)
        ctx.state.reset.connect(self._state_changed)
        self.refresh()

    # --- input forwarding ---------------------------------------------------------------
    def _state_changed(self, *_):
        if not self.presenter.has_input() and len(self.ctx.state.image_paths) >= 2:
            self.presenter.use_images(self.ctx.state.image_paths)

    def _centre_dragged(self, item) -> None:
        pos = item.pos()
        self.presenter.set_centre(float(pos.x()), float(pos.y()))

    def _busy(self, on: bool) -> None:
        self.demo_button.setEnabled(not on)
        self.kind.setEnabled(not on)
        self.refine.setEnabled(not on)
        self.centre.movable = not on

    # --- display ------------------------------------------------------------------------
    def refresh(self) -> None:
        self._draw()
        self.status_changed.emit()

    def _draw(self) -> None:
        p = self.presenter
        if not p.has_input():
            self.show_empty("Radially symmetric self-calibration needs two or more images of one "
                            "plane (any texture, unknown motion). Load them in Images, or try the "
                            "simulated demo.", "Load simulated demo", p.load_demo)
            return
        self.show_content()
        self.source.setText(p.source)
        self.canvas.set_image(p.image, keep_view=True)
        self.canvas.clear_lines()
        res = p.result
        self.summary.setText(p.summary() or "Press Self-calibrate: matches per circle → K = L M → "
                             "distortion-centre search.")
        if res is None:
            self.scatter_in.setData([], [])
            self.scatter_out.setData([], [])
            self.centre.hide()
            return
        fit = res.fit
        inl, out = [], []
        th = np.linspace(0, 2 * np.pi, 181)
        for r, pi, po in p.circles_to_draw():
            self.canvas.add_polyline(fit.centre + r * np.column_stack([np.cos(th), np.sin(th)]),
                                     rgb=(80, 170, 255), width=1.2)
            inl.append(pi)
            out.append(po)
        pin = np.vstack(inl) if inl else np.zeros((0, 2))
        pout = np.vstack(out) if out else np.zeros((0, 2))
        self.scatter_in.setData(pin[:, 0], pin[:, 1])
        self.scatter_out.setData(pout[:, 0], pout[:, 1])
        self.centre.setPos(float(fit.centre[0]), float(fit.centre[1]))
        self.centre.show()
        hm = p.heat_map()
        if hm is not None:
            grid, u0, v0, step = hm
            finite = grid[np.isfinite(grid)]
            self.heat_img.setImage(np.nan_to_num(grid, nan=np.nanmax(finite) if finite.size else 0.0))
            self.heat_img.setRect(u0 - step / 2, v0 - step / 2, step * grid.shape[1], step * grid.shape[0])
            self.heat_best.setData([fit.centre[0]], [fit.centre[1]])
        self.spectrum.set_values(fit.singular_values, nullity=0)
        self.verdict.setText(p.rank_verdict())
        self.profile.clear()
        prof = fit.profile
        pen = pg.mkPen((80, 170, 255), width=2)
        if prof.kind == "central":
            self.profile.setLabel("left", "θ (ray angle from the axis, deg)")
            self.profile.plot(prof.radii_px, np.degrees(prof.theta), pen=pen, name="θ(r̆)")
            return
        self.profile.setLabel("left", "r (cone radius), d (cone vertex)")
        self.profile.plot(prof.radii_px, prof.r, pen=pen, name="r(r̆)")
        self.profile.plot(prof.radii_px, prof.d, pen=pg.mkPen((255, 150, 60), width=2), name="d(r̆)")

    def badge(self) -> str:
        f = self.presenter.result
        if f is None:
            return "views of a plane" if self.presenter.has_input() else "no plane views"
        return f"{len(f.fit.profile.radii_px)} circles"
