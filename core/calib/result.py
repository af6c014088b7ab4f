"""The result of a calibration: a model, the target poses it was solved with, residuals.

Synopsis::

    cal = calibrate_generic(matches, "central", image_size=(w, h))   # core.calib.chain
    cal.model                     # a CameraModel (GenericModel for generic results)
    cal.pose("img3")              # (R (3,3), t (3,)): X_model = R @ X_target + t
    cal.rms_px(), cal.p95_px()    # reprojection figures over inlier observations
    cal.ray_point_rms()           # 3D ray–point distance RMS, target units
    for s in cal.steps: ...       # the chaining history (ChainStep), for replay in the GUI
    d = cal.to_dict(); same = Calibration.from_dict(d)

Per-image arrays (``residuals_px``, ``ray_point``, ``outliers``, ``used``) are
aligned with that image's :class:`core.matches.ImageMatches` arrays (all N points
of the image, including those rejected in the match set), so that a viewer can
draw them directly over the detections.

RMS everywhere is ``sqrt(sum ||e||^2 / N)`` (pixel distance, not per coordinate),
pooled over the observations that were used and not flagged as outliers.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.calib.errors import CalibrationError
from core.calib.record import ChainRecord, ParametricRecord, record_from_dict
from core.models import model_from_dict

ACTIONS = ("init", "add", "bundle", "remove", "outliers")
FRAMES = ("grid:0", "camera")


@dataclass(frozen=True)
class ChainStep:
    """One step of the complete calibration, recorded for replay.

    index: position in the chain (0 = initialisation);
    action: one of ``init`` (linear multi-grid start), ``add`` (a grid posed against
    the known rays and the rays recomputed), ``bundle`` (bundle adjustment),
    ``remove`` (a grid dropped), ``outliers`` (observations flagged and refit);
    image_ids: the grid(s) this step concerns;
    grids_in: image ids of every grid calibrated after the step, in chain order;
    rms_per_grid: image id -> ray–point RMS (target units) of that grid after the step;
    reproj_rms_px: pooled reprojection RMS in pixels after the step, or None when not
    computed at this step;
    n_rays: number of calibrated rays after the step;
    message: a one-line human-readable account.
    """

    index: int
    action: str
    image_ids: tuple[str, ...]
    grids_in: tuple[str, ...]
    rms_per_grid: dict
    reproj_rms_px: float | None = None
    n_rays: int = 0
    message: str = ""

    def to_dict(self) -> dict:
        return {
            "index": int(self.index), "action": self.action,
            "image_ids": list(self.image_ids), "grids_in": list(self.grids_in),
            "rms_per_grid": {k: float(v) for k, v in self.rms_per_grid.items()},
            "reproj_rms_px": None if self.reproj_rms_px is None else float(self.reproj_rms_px),
            "n_rays": int(self.n_rays), "message": self.message,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ChainStep":
        r = d.get("reproj_rms_px")
        return cls(int(d["index"]), str(d["action"]), tuple(d["image_ids"]),
                   tuple(d["grids_in"]), {str(k): float(v) for k, v in d["rms_per_grid"].items()},
                   None if r is None else float(r), int(d.get("n_rays", 0)),
                   str(d.get("message", "")))


def _pooled(arrays, masks) -> np.ndarray:
    """Concatenate per-image residual arrays, keeping masked finite rows."""
    parts = []
    for a, m in zip(arrays, masks):
        a = np.asarray(a, float)
        a = a.reshape(len(a), -1)
        keep = m & np.isfinite(a).all(axis=1)
        parts.append(a[keep])
    if not parts:
        return np.zeros((0, 1))
    return np.concatenate(parts, axis=0)


@dataclass(frozen=True)
class Calibration:
    """A calibrated camera model with the target poses and residuals it was solved with.

    model: a :class:`core.models.CameraModel` (``GenericModel`` for generic results);
    frame: ``"grid:0"`` (the reference grid's frame) or ``"camera"``;
    image_ids: (K,) ids of the posed grids, in the order of ``R`` and ``t``;
    R: (K, 3, 3), t: (K, 3): pose of each grid, ``X_model = R @ X_target + t``;
    residuals_px: image id -> (N, 2) reprojection residuals (projected − observed, px),
    NaN where the point could not be projected;
    ray_point: image id -> (N,) distance of each mapped target point to its ray
    (target units), NaN where the pixel has no ray;
    outliers: image id -> (N,) bool, observations flagged as outliers (not used in the
    final fit);
    used: image id -> (N,) bool, observations that entered the calibration (active in
    the match set, with a ray, not outliers);
    steps: the chaining history;
    warnings: one-line warnings (degeneracies, conventions applied, model advice);
    time_s: wall-clock time of the calibration;
    record: what the run found besides the model (:mod:`core.calib.record`): a
    ``ChainRecord`` (generic: reference grid, overlap, linear spectrum, verdict …), a
    ``ParametricRecord`` (parameter covariance), or None.
    """

    model: object
    frame: str
    image_ids: tuple[str, ...]
    R: np.ndarray
    t: np.ndarray
    residuals_px: dict
    ray_point: dict
    outliers: dict
    steps: tuple[ChainStep, ...] = ()
    warnings: tuple[str, ...] = ()
    time_s: float = 0.0
    record: ChainRecord | ParametricRecord | None = None
    used: dict = field(default_factory=dict)

    # --- access --------------------------------------------------------------------
    @property
    def info(self) -> dict:
        """The record as the flat dict sessions and reports store (``record.to_dict()``;
        empty without a record)."""
        return {} if self.record is None else self.record.to_dict()

    @property
    def kind(self) -> str:
        return getattr(self.model, "kind", "central")

    def pose(self, image_id: str) -> tuple[np.ndarray, np.ndarray]:
        """(R (3,3), t (3,)) of one posed grid; KeyError if it was not posed."""
        k = self.image_ids.index(image_id)
        return self.R[k], self.t[k]

    def _mask(self, image_id: str, n: int, include_outliers: bool) -> np.ndarray:
        m = np.asarray(self.used.get(image_id, np.ones(n, bool)), bool).copy()
        if include_outliers:
            m |= np.asarray(self.outliers.get(image_id, np.zeros(n, bool)), bool)
        else:
            m &= ~np.asarray(self.outliers.get(image_id, np.zeros(n, bool)), bool)
        return m

    def pixel_errors(self, include_outliers: bool = False, image_ids=None) -> np.ndarray:
        """(M,) reprojection error lengths in pixels, pooled over the chosen images."""
        ids = list(self.residuals_px) if image_ids is None else list(image_ids)
        arrs = [self.residuals_px[i] for i in ids]
        masks = [self._mask(i, len(a), include_outliers) for i, a in zip(ids, arrs)]
        e = _pooled(arrs, masks)
        return np.linalg.norm(e, axis=1)

    def ray_point_errors(self, include_outliers: bool = False, image_ids=None) -> np.ndarray:
        """(M,) ray–point distances (target units), pooled over the chosen images."""
        ids = list(self.ray_point) if image_ids is None else list(image_ids)
        arrs = [self.ray_point[i] for i in ids]
        masks = [self._mask(i, len(a), include_outliers) for i, a in zip(ids, arrs)]
        return _pooled(arrs, masks)[:, 0]

    # --- summary figures -------------------------------------------------------------
    def rms_px(self, **kw) -> float:
        e = self.pixel_errors(**kw)
        return float(np.sqrt(np.mean(e ** 2))) if e.size else float("nan")

    def median_px(self, **kw) -> float:
        e = self.pixel_errors(**kw)
        return _quantile(e, 0.5) if e.size else float("nan")

    def p95_px(self, **kw) -> float:
        e = self.pixel_errors(**kw)
        return _quantile(e, 0.95) if e.size else float("nan")

    def max_px(self, **kw) -> float:
        e = self.pixel_errors(**kw)
        return float(np.max(e)) if e.size else float("nan")

    def ray_point_rms(self, **kw) -> float:
        e = self.ray_point_errors(**kw)
        return float(np.sqrt(np.mean(e ** 2))) if e.size else float("nan")

    def n_observations(self) -> int:
        """Number of observations used in the final fit (inliers with a ray)."""
        return int(sum(self._mask(i, len(a), False).sum() for i, a in self.ray_point.items()))

    def n_outliers(self) -> int:
        return int(sum(np.asarray(o, bool).sum() for o in self.outliers.values()))

    def summary(self) -> dict:
        """The per-model figures of ARCHITECTURE.md's report that this result knows."""
        return {
            "kind": self.kind, "rms_px": self.rms_px(), "median_px": self.median_px(),
            "p95_px": self.p95_px(), "max_px": self.max_px(),
            "ray_point_rms": self.ray_point_rms(), "n_images": len(self.image_ids),
            "n_observations": self.n_observations(), "n_outliers": self.n_outliers(),
            "time_s": float(self.time_s), "params": self.info.get("n_params"),
            "warnings": list(self.warnings),
        }

    # --- serialisation -------------------------------------------------------------
    def to_dict(self) -> dict:
        """Plain dict; numpy arrays are left as arrays (the session writer stores them in
        a sidecar), everything else is JSON-safe."""
        return {
            "model": self.model.to_dict(),
            "frame": self.frame,
            "image_ids": list(self.image_ids),
            "R": np.asarray(self.R, float), "t": np.asarray(self.t, float),
            "residuals_px": {k: np.asarray(v, float) for k, v in self.residuals_px.items()},
            "ray_point": {k: np.asarray(v, float) for k, v in self.ray_point.items()},
            "outliers": {k: np.asarray(v, bool) for k, v in self.outliers.items()},
            "used": {k: np.asarray(v, bool) for k, v in self.used.items()},
            "steps": [s.to_dict() for s in self.steps],
            "warnings": list(self.warnings),
            "time_s": float(self.time_s),
            "info": self.info,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Calibration":
        if not isinstance(d, dict) or "model" not in d:
            raise CalibrationError("calibration description must be a dict with a 'model' entry")
        frame = str(d.get("frame", "grid:0"))
        if frame not in FRAMES:
            raise CalibrationError(f"unknown calibration frame {frame!r}; known: {', '.join(FRAMES)}")
        ids = tuple(str(i) for i in d["image_ids"])
        R = np.asarray(d["R"], float).reshape(len(ids), 3, 3)
        t = np.asarray(d["t"], float).reshape(len(ids), 3)
        return cls(
            model=model_from_dict(d["model"]), frame=frame, image_ids=ids, R=R, t=t,
            residuals_px={str(k): np.asarray(v, float).reshape(-1, 2)
                          for k, v in d.get("residuals_px", {}).items()},
            ray_point={str(k): np.asarray(v, float).reshape(-1)
                       for k, v in d.get("ray_point", {}).items()},
            outliers={str(k): np.asarray(v, bool).reshape(-1)
                      for k, v in d.get("outliers", {}).items()},
            used={str(k): np.asarray(v, bool).reshape(-1) for k, v in d.get("used", {}).items()},
            steps=tuple(ChainStep.from_dict(s) for s in d.get("steps", ())),
            warnings=tuple(str(w) for w in d.get("warnings", ())),
            time_s=float(d.get("time_s", 0.0)),
            record=record_from_dict(d.get("info", {})),
        )


def _quantile(e: np.ndarray, q: float) -> float:
    """np.quantile(e, q) of a non-empty 1-D array (its linear method), without its first
    call importing numpy.ma (5 ms of a command-line calibration); NaN if one is NaN."""
    s = np.sort(e)
    return float("nan") if np.isnan(s[-1]) else float(np.interp(q * (s.size - 1), np.arange(s.size), s))
