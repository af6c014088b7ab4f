"""One call for a matched pair of mixed cameras: estimate F (optionally robustly) and report.

This is the entry point of the command line and of the GUI step "Mixed cameras".

Synopsis::

    est = estimate_pair(px1, px2, ("para", "persp"), ransac=True, threshold=1.5,
                        progress=cb, cancel=event)
    est.fundamental, est.inliers, est.d1, est.d2, est.residuals, est.summary()
    curve = epipolar_curve(est.fundamental, (u, v), source=1, image_size=(w, h))
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from core.jobs import Reporter

from .curves import epipolar_residuals, epipoles
from .estimate import estimate_fundamental
from .fundamental import Fundamental, pair_spec
from .ransac import ransac_fundamental


@dataclass(frozen=True)
class PairEstimate:
    """fundamental; inliers (N,) bool; d1, d2 (N,) px distances to the epipolar curves in
    images 1 and 2; residuals (N,) px combined; iterations (0 without RANSAC); time_s."""

    fundamental: Fundamental
    inliers: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    residuals: np.ndarray
    iterations: int
    time_s: float

    def summary(self) -> dict:
        """JSON-safe figures: sizes, rank, residual statistics over inliers (px), epipoles."""
        e = self.residuals[self.inliers]
        f = self.fundamental
        return {
            "pair": f.spec.name, "shape": list(f.spec.shape), "rank": f.spec.rank,
            "dof": f.spec.dof, "n": int(len(self.inliers)), "n_inliers": int(self.inliers.sum()),
            "rms_px": float(np.sqrt(np.mean(e ** 2))) if len(e) else float("nan"),
            "median_px": float(np.median(e)) if len(e) else float("nan"),
            "max_px": float(np.max(e)) if len(e) else float("nan"),
            "rms_image1_px": float(np.sqrt(np.mean(self.d1[self.inliers] ** 2))),
            "rms_image2_px": float(np.sqrt(np.mean(self.d2[self.inliers] ** 2))),
            "epipoles1": epipoles(f, 1).tolist(), "epipoles2": epipoles(f, 2).tolist(),
            "iterations": self.iterations, "time_s": self.time_s,
            "singular_values": f.singular_values().tolist(), "F": f.F.tolist(),
        }


def estimate_pair(px1: np.ndarray, px2: np.ndarray, cameras, *, ransac: bool = False,
                  threshold: float = 1.0, confidence: float = 0.999,
                  max_iterations: int = 20000, seed: int | None = 0, progress=None,
                  cancel=None) -> PairEstimate:
    """Lifted F of a matched pair (N,2) + (N,2) for camera kinds ``cameras = (kind1, kind2)``.

    Without RANSAC every point is an inlier and the linear estimate is refined on all of
    them. Raises the refusals of core.epipolar (NoBilinearForm, TooFewCorrespondences,
    Degenerate) and core.jobs.Cancelled.
    """
    k1, k2 = cameras
    spec = pair_spec(k1, k2)
    t0 = time.perf_counter()
    if ransac:
        res = ransac_fundamental(px1, px2, spec, threshold=threshold, confidence=confidence,
                                 max_iterations=max_iterations, seed=seed, progress=progress,
                                 cancel=cancel)
        fund, it = res.fundamental, res.iterations
    else:
        rep = Reporter(progress, cancel, total=1)
        rep.check()
        fund, it = estimate_fundamental(px1, px2, spec), 0
        rep.step(f"{spec.name}: linear estimate")
    d1, d2, e = epipolar_residuals(fund, px1, px2)
    inl = np.isfinite(e) & (e < threshold) if ransac else np.ones(len(e), bool)
    return PairEstimate(fund, inl, d1, d2, e, it, time.perf_counter() - t0)
