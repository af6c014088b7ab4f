"""The working state of one generic calibration run, shared by its stages.

The pipeline (:mod:`core.calib.chain`) hands one :class:`ChainState` to each stage —
a start (:mod:`core.calib.starts`), the growing of the chain (:mod:`core.calib.grow`),
the sides and mirror (:mod:`core.calib.sides`) and the finish (:mod:`core.calib.finish`);
each stage changes it in place. It is never returned to a caller: the finish assembles
a frozen :class:`core.calib.result.Calibration` from it.

Unknowns and frames (all in the reference grid's frame): poses ``R`` (K, 3, 3), ``t``
(K, 3) with X = R Q + t, NaN for grids not posed yet; rays ``origins``, ``directions``
(P, 3) per table pixel, NaN where a pixel has no ray yet; ``center`` (3,) for central
rays, ``axis`` = (point (3,), unit direction (3,)) for axial ones. ``drop`` (K, P) bool
marks observations removed as outliers.

Synopsis::

    ch = ChainState(table, "central", planar=True, robust=True, rep=Reporter(None))
    ch.refit_rays(); ch.log_step("init", group, "…")
    sol, prob, rays, obs = ch.bundle(weights=True)
"""
from __future__ import annotations

import numpy as np

from core.calib.bundle import RayProblem, RayState, bundle_adjust
from core.calib.pixels import PixelTable
from core.calib.rays import fit_rays
from core.calib.reprojection import reprojection_weights
from core.calib.result import ChainStep

#: Relative cost decrease at which the intermediate bundle adjustments (during the chain,
#: the first all-grid solve) stop: each is refined by a later one, the last solves of
#: :func:`core.calib.finish.final_bundle` run to the default 1e-10. The robust outlier
#: rounds do not use it: they judge each observation by residuals that must be converged
#: (stopped early on sparse stereo data they kept a wrong basin, test_calib_chain).
ROUGH_FTOL = 1e-6


def ray_point_rms_per_grid(table, R, t, origins, directions, grids, seen=None) -> dict:
    """{image id: ray–point RMS (target units)} of the posed grids on the calibrated rays.

    seen: (K, P) bool observations to use (default ``table.seen``)."""
    out = {}
    has = np.isfinite(directions).all(axis=1)
    seen = table.seen if seen is None else seen
    for k in grids:
        m = seen[k] & has
        if not m.any():
            out[str(table.image_ids[k])] = float("nan")
            continue
        X = table.Q[k, m] @ R[k].T + t[k]
        y = X - origins[m]
        d = directions[m]
        perp = y - np.einsum("ij,ij->i", y, d)[:, None] * d
        out[str(table.image_ids[k])] = float(np.sqrt(np.mean(np.sum(perp ** 2, axis=1))))
    return out


class ChainState:
    """Mutable working state of one calibration run (see the module docstring).

    table: the :class:`core.calib.pixels.PixelTable`; kind: the kind of the rays being
    fitted now; planar: planar targets; robust: robust poses and losses; rep: the
    run's :class:`core.jobs.Reporter`; notes: the :class:`core.calib.record.ChainRecord`
    fields found so far (by name); warnings: one-line warnings so far; flipped: image
    ids whose side was flipped by the user.
    """

    def __init__(self, table, kind, planar, robust, rep):
        self.table, self.kind, self.planar, self.robust, self.rep = table, kind, planar, robust, rep
        self.table_seen = table.seen
        K, P = table.Q.shape[:2]
        self.R = np.full((K, 3, 3), np.nan)
        self.t = np.full((K, 3), np.nan)
        self.posed: list[int] = []
        self.center = None
        self.axis = None
        self.origins = np.full((P, 3), np.nan)
        self.directions = np.full((P, 3), np.nan)
        self.drop = np.zeros((K, P), bool)     # observations removed as outliers
        self.obs_weight = np.ones((K, P))      # per-observation weights (docs/algorithms.md §6.1)
        self.steps: list[ChainStep] = []
        self.last_ba_size = 0
        self.notes: dict = {}
        self.warnings: list[str] = []
        self.flipped: list[str] = []

    @property
    def ids(self) -> list[str]:
        return [str(i) for i in self.table.image_ids]

    # rays ------------------------------------------------------------------------------
    def refit_rays(self, kind=None):
        kind = kind or self.kind
        o, d, _ = fit_rays(self.table_view(), self.R, self.t, kind, center=self.center,
                           axis=self.axis, grids=self.posed)
        self.origins, self.directions = o, d

    def leave_out_thin_grids(self) -> None:
        """Unpose every grid but the reference left with fewer than 3 observations on
        calibrated rays (the outlier rounds can leave one so: the bundle cannot pose it),
        with a warning; the rays are refitted without it."""
        while True:
            has, seen = self.has_ray(), self.seen()
            thin = {k: int((seen[k] & has).sum()) for k in self.posed[1:]}
            thin = {k: n for k, n in thin.items() if n < 3}
            if not thin:
                return
            for k, n in thin.items():
                self.posed.remove(k)
                self.R[k], self.t[k] = np.nan, np.nan
                why = (f"grid {self.ids[k]} left out: only {n} of its points remain on "
                       "calibrated rays after the outlier rounds (at least 3 needed)")
                self.log_note("remove", (self.ids[k],), why)
                self.warnings.append(why)
            self.refit_rays()

    def table_view(self):
        """The pixel table without the dropped observations."""
        if not self.drop.any():
            return self.table
        Q = self.table.Q.copy()
        Q[self.drop] = np.nan
        return PixelTable(self.table.pixels, Q, self.table.interpolated, self.table.image_ids)

    def seen(self):
        return self.table_seen & ~self.drop

    def has_ray(self) -> np.ndarray:
        """(P,) bool: table pixels with a calibrated ray."""
        return np.isfinite(self.directions).all(axis=1)

    # recording ------------------------------------------------------------------------
    def log_step(self, action, ids, message, reproj=None):
        """Append a :class:`ChainStep` (grid indices ``ids``) with the per-grid RMS now."""
        rms = ray_point_rms_per_grid(self.table, self.R, self.t, self.origins,
                                     self.directions, self.posed, self.seen())
        self.steps.append(ChainStep(
            len(self.steps), action, tuple(str(self.table.image_ids[k]) for k in ids),
            tuple(str(self.table.image_ids[k]) for k in self.posed), rms, reproj,
            int(self.has_ray().sum()), message))

    def log_note(self, action, ids: tuple[str, ...], message):
        """Append a :class:`ChainStep` that changed no figure (a skip, a removal)."""
        self.steps.append(ChainStep(len(self.steps), action, ids,
                                    tuple(self.ids[j] for j in self.posed), {}, None,
                                    int(self.has_ray().sum()), message))

    # bundle adjustment ------------------------------------------------------------------
    def problem(self, kind=None, weights=False, include_dropped=False):
        """(RayProblem, RayState, rays (n,) table pixels of the state's rays, obs (M, 2)
        (grid, pixel) of each residual) of the posed grids on the calibrated rays."""
        kind = kind or self.kind
        has = self.has_ray()
        seen = self.table_seen if include_dropped else self.seen()
        rays = np.flatnonzero(has)
        ray_of = np.full(len(has), -1)
        ray_of[rays] = np.arange(len(rays))
        ri, gi, Q, obs = [], [], [], []
        for slot, k in enumerate(self.posed):
            p = np.flatnonzero(seen[k] & has)
            ri.append(ray_of[p])
            gi.append(np.full(len(p), slot))
            Q.append(self.table.Q[k, p])
            obs.append(np.column_stack([np.full(len(p), k), p]))
        prob = RayProblem.build(kind, np.concatenate(ri), np.concatenate(gi),
                                np.concatenate(Q), len(rays), len(self.posed), 0)
        st = RayState(kind, self.origins[rays], self.directions[rays], self.R[self.posed],
                      self.t[self.posed], center=self.center,
                      axis_point=None if self.axis is None else self.axis[0],
                      axis_dir=None if self.axis is None else self.axis[1])
        obs = np.concatenate(obs)
        if weights:
            W = reprojection_weights(prob, st, self.table.pixels[rays])
            prob = prob.with_weights(W * self.obs_weight[obs[:, 0], obs[:, 1]][:, None, None])
        return prob, st, rays, obs

    def adopt(self, st: RayState, rays):
        self.origins[:] = np.nan
        self.directions[:] = np.nan
        self.origins[rays] = st.origins
        self.directions[rays] = st.directions
        self.R[self.posed] = st.R
        self.t[self.posed] = st.t
        if st.kind == "central":
            self.center = np.asarray(st.center, float)
        if st.kind == "axial":
            self.axis = (np.asarray(st.axis_point, float), np.asarray(st.axis_dir, float))

    def bundle(self, kind=None, weights=False, loss="linear", f_scale=1.0, max_nfev=50,
               ftol=1e-10):
        """Bundle-adjust the posed grids and adopt the result; ftol: relative decrease
        of the cost below which it stops (:data:`ROUGH_FTOL` for the intermediate
        solves that a final one refines)."""
        prob, st, rays, obs = self.problem(kind, weights)
        sol = bundle_adjust(prob, st, loss=loss, f_scale=f_scale, max_nfev=max_nfev,
                            ftol=ftol, cancel=self.rep.cancel)
        self.adopt(sol.state, rays)
        return sol, prob, rays, obs
