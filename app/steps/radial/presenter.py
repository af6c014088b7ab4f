"""Presenter of the radially symmetric self-calibration step: state, core calls, jobs.

    pres = RadialPresenter(ctx)
    pres.load_demo()                  # a simulated fisheye: two views of a textured plane
    pres.use_images(paths)            # or the session's images (dense DIS matches)
    pres.run()                        # background: matches → centre search → calibration
    pres.set_centre(u, v)             # re-calibrate at a dragged centre (background)
    pres.result, pres.image           # the RadialResult, the reference image (H, W) uint8

Signals: ``changed`` (new result or input); the run's ``busy_changed(bool)`` /
``progress(done, total, message)`` / ``finished`` / ``failed(message)`` / ``cancelled``
are those of ``control`` (a :class:`app.job_control.JobControl`, shared by all steps).
A failed run is also reported through ``ctx.error``. No widgets here.
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QObject, Signal

from app.job_control import JobControl
from core.selfcal import RadialOptions, RadialResult, ViewPair, self_calibrate_radial
from core.selfcal.radial_factor import k_rank

DEMO_SIZE = (640, 480)
#: The centre search's grid steps (px) per score: the transfer score grids the first only
#: (then refines the centre freely), the azimuth one refines level by level.
STEPS = {"transfer": (16.0,), "azimuth": (2.0, 1.0)}


def _demo():
    """(reference image, [ViewPair], true centre): a simulated fisheye 3 px off-centre,
    matches on 42 distortion circles of each view (both directions)."""
    from core.sim.plane_views import circle_matches, plane_views, radial_camera, render_plane

    cam, fr = radial_camera("fisheye", DEMO_SIZE, (3.0, -2.0))
    views = plane_views(cam, fr, 2, seed=2, tilt_deg=20.0)
    radii = np.arange(12.0, 220.0, 5.0) + 1.0
    p, q = circle_matches(views, 1, radii, 16, seed=1)
    p2, q2 = circle_matches(views, 0, radii, 16, seed=2, ref=1)
    return render_plane(views, 0), [ViewPair(p, q, q2, p2)], fr.centre


class RadialPresenter(QObject):
    changed = Signal()

    def __init__(self, ctx, parent=None):
        super().__init__(parent)
        self.ctx = ctx
        self.kind = "central"
        self.refine = True      # central: the joint refinement after the factorisation (the default)
        self.image: np.ndarray | None = None
        self.pairs: list[ViewPair] = []
        self.paths: list[str] = []
        self.result = None
        self.source = ""
        self.control = JobControl(ctx.runner, self)
        self.control.finished.connect(self._done)
        self.control.failed.connect(lambda m: self.ctx.error(f"radial self-calibration failed: {m}"))

    @property
    def job(self):
        return self.control.job

    # --- input ------------------------------------------------------------------------
    def load_demo(self) -> None:
        self.image, self.pairs, _ = _demo()
        self.paths, self.result, self.source = [], None, "simulated fisheye, two views of a plane"
        self.changed.emit()

    def use_images(self, paths: list[str]) -> None:
        self.paths = list(paths)
        self.pairs, self.result, self.source = [], None, f"{len(paths)} session images"
        import cv2
        self.image = cv2.imread(self.paths[0], cv2.IMREAD_GRAYSCALE) if self.paths else None
        self.changed.emit()

    def set_kind(self, kind: str) -> None:
        self.kind = kind

    def set_refine(self, on: bool) -> None:
        self.refine = bool(on)

    def has_input(self) -> bool:
        return bool(self.pairs) or len(self.paths) >= 2

    def image_size(self) -> tuple[int, int]:
        h, w = self.image.shape[:2]
        return (w, h)

    # --- work -------------------------------------------------------------------------
    def _matches(self, progress, cancel):
        if self.pairs:
            return self.pairs
        import cv2

        from core.selfcal.radial_matching import dense_pair
        imgs = [cv2.imread(p, cv2.IMREAD_GRAYSCALE) for p in self.paths]
        out = []
        for k, im in enumerate(imgs[1:], 1):
            progress(k - 1, len(imgs) - 1, "dense matching")
            out.append(dense_pair(imgs[0], im))
        return out

    def run(self) -> None:
        if not self.has_input() or self.job is not None:
            return
        opts = RadialOptions(kind=self.kind, refine=self.refine)
        size = self.image_size()

        def work(progress, cancel):
            pairs = self._matches(progress, cancel)
            return pairs, self_calibrate_radial(pairs, size, opts, steps=STEPS[opts.search_score],
                                                progress=progress, cancel=cancel)
        self._start("Radial self-calibration", work)

    def set_centre(self, u: float, v: float) -> None:
        """Re-calibrate at a user-chosen centre (the search map is kept)."""
        if not self.pairs or self.job is not None:
            return
        opts = RadialOptions(kind=self.kind, refine=self.refine)
        pairs, old, size = self.pairs, self.result, self.image_size()

        def work(progress, cancel):
            fit = self_calibrate_radial(pairs, size, opts, centre=(u, v)).fit
            return pairs, RadialResult(fit, old.search if old else None, fit.warnings)
        self._start("Radial self-calibration at the chosen centre", work)

    def cancel(self) -> None:
        self.control.cancel()

    def _start(self, name, work) -> None:
        self.control.start(name, work)

    def _done(self, out) -> None:
        self.pairs, self.result = out
        self.changed.emit()

    # --- derived display data ------------------------------------------------------------
    def circles_to_draw(self, n: int = 8) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """Up to n circles of the first direction: (radius px, inlier px (k, 2), outlier px)."""
        if self.result is None:
            return []
        fit = self.result.fit
        d = fit.directions[0]
        rings = sorted(d.rings)
        pick = [rings[i] for i in np.linspace(0, len(rings) - 1, min(n, len(rings))).astype(int)]
        ref = self.pairs[d.pair].first
        out = []
        for ring in pick:
            g = d.rings[ring]
            inl = d.fits[ring].inliers
            out.append((float(np.mean(d.pol.r_ref[g])), ref[g[inl]], ref[g[~inl]]))
        return out

    def heat_map(self):
        """(grid (ny, nx) scores, u0, v0, step) of the coarsest search level, or None."""
        s = None if self.result is None else self.result.search
        if s is None:
            return None
        lv = s.level == 0
        c, v = s.centres[lv], s.scores[lv]
        us, vs = np.unique(c[:, 0]), np.unique(c[:, 1])
        grid = np.full((len(vs), len(us)), np.nan)
        grid[np.searchsorted(vs, c[:, 1]), np.searchsorted(us, c[:, 0])] = v
        step = float(us[1] - us[0]) if len(us) > 1 else 1.0
        return np.where(np.isfinite(grid), grid, np.nan), float(us[0]), float(vs[0]), step

    def rank_verdict(self) -> str:
        if self.result is None:
            return ""
        s = self.result.fit.singular_values
        o = RadialOptions()
        rank = k_rank(s, o.rank_tol, o.rank_gap)
        return (f"K: s2/s1 = {s[1] / s[0]:.2g}, s3/s2 = {s[2] / s[1]:.2g} → "
                + ("rank 2: non-central" if rank == 2 else "rank 1: central"))

    def summary(self) -> str:
        if self.result is None:
            return ""
        f = self.result.fit
        per = np.array([len(fit.inliers) for d in f.directions for fit in d.fits.values()])
        n = sum(int(fit.inliers.sum()) for d in f.directions for fit in d.fits.values())
        w = "; ".join(self.result.warnings)
        r = f.refinement
        refined = (f" · refined on {r.n_matches} matches: transfer RMS {r.rms_px:.3f} px "
                   f"({100 * r.inlier_fraction:.0f} % within 3 px)" if r is not None else "")
        sg = self.result.centre_sigma
        pm = f" ± ({sg[0]:.1f}, {sg[1]:.1f})" if sg is not None else ""
        return (f"centre ({f.centre[0]:.1f}, {f.centre[1]:.1f}){pm} px · {len(f.profile.radii_px)} circles, "
                f"{per.min()}–{int(np.median(per))}–{per.max()} matches per circle (min–median–max) · "
                f"RANSAC inliers {n}/{per.sum()} · azimuth RMS {f.rms_px:.3f} px (factorisation)"
                + refined + (f" · ⚠ {w}" if w else ""))

