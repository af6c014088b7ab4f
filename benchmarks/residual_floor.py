"""What the best parametric fits leave in their residuals on the catadioptric sets (issue #13).

Issue #13 asks the smooth central model to beat the best parametric model's CV RMS by
10 % where the parametric models leave systematic residuals. This measures, per set and
parametric model (unweighted fit, every detected corner, RMS per point, px):

* detector floor — √2 × RMS of ``ImageMatches.sigma_px`` (each corner's standard error
  propagated from the image noise);
* data floor — per image, a polynomial map of degree d (5, 6, 7) from board to pixel
  coordinates, σ̂ = √(Σ‖e‖² · 2 / (2N − p)): the noise level no model with one pose per
  image and a smooth image of the board can go below (iid corner errors);
* the fit's in-sample RMS and CV RMS (:func:`core.calib.compare.cross_validate`, the
  comparison's protocol and its default, σ-weighted fit);
* camera-fixed structure — the residuals minus the mean residual of the *other* images
  in the same image cell (cells of 160, 100, 64, 40 px): what a correction of the camera
  model (a function of the pixel, learned from other images) could remove;
* board-fixed structure — the residuals minus the image of a 3-D displacement of each
  target corner fitted (first order, camera and poses held) to the *other* images;
* a board sag Z = a x² + b y² + c x y (x, y ∈ [−1, 1] over the board) fitted jointly with
  the camera and the poses: its in-sample and CV RMS on the same folds.

    python benchmarks/residual_floor.py [--sets a,b] [--models unified,fisheye]
"""
from __future__ import annotations

import argparse

import cv2
import numpy as np
from scipy.optimize import least_squares

from core.calib.compare import FOLDS, cross_validate, fold_split
from core.calib.parametric import Observations, calibrate_parametric, poses_for, transform
from benchmarks.omnidir_reference import SETS, detect

DEGREES = (5, 6, 7)
CELLS = (160, 100, 64, 40)


def detector_floor(ms) -> float:
    s = np.concatenate([im.sigma_px[im.active_mask] for im in ms.accepted()])
    return float(np.sqrt(2 * np.nanmean(s ** 2)))


def polynomial_floor(ms, degree: int) -> float:
    sse, n_res, n_coef = 0.0, 0, 0
    for im in ms.accepted():
        m = im.active_mask
        X, q = im.points[m, :2], im.pixels[m]
        X = (X - X.mean(0)) / X.std(0).max()
        A = np.stack([X[:, 0] ** i * X[:, 1] ** j for i in range(degree + 1)
                      for j in range(degree + 1 - i)], axis=1)
        c = np.linalg.lstsq(A, q, rcond=None)[0]
        sse += float(np.sum((A @ c - q) ** 2))
        n_res, n_coef = n_res + q.size, n_coef + 2 * A.shape[1]
    return float(np.sqrt(2 * sse / (n_res - n_coef))) if n_res > n_coef else float("nan")


def rms(e) -> float:
    return float(np.sqrt(np.mean(np.sum(np.reshape(e, (-1, 2)) ** 2, axis=1))))


def leave_image_out(res, index, groups) -> np.ndarray:
    """res (N, 2) minus the mean residual of the other images' observations in its group."""
    out = res.copy()
    for n in range(len(res)):
        s = (groups == groups[n]) & (index != index[n])
        if s.any():
            out[n] -= res[s].mean(axis=0)
    return out


def board_displacement_left(cal, obs, res) -> np.ndarray:
    """res minus the image (first order) of each corner's 3-D displacement fitted to the
    other images."""
    _, JX, _ = cal.model.project_jacobian(transform(cal.R, cal.t, obs.image_index, obs.points))
    Jb = JX @ cal.R[obs.image_index]                         # ∂pixel/∂(target X, Y, Z)
    _, corner = np.unique(obs.points, axis=0, return_inverse=True)
    out = res.copy()
    for n in range(len(res)):
        s = (corner == corner[n]) & (obs.image_index != obs.image_index[n])
        d = np.linalg.lstsq(Jb[s].reshape(-1, 3), -res[s].reshape(-1), rcond=None)[0]
        out[n] += Jb[n] @ d
    return out


class Sag:
    """Joint fit of a parametric model, the poses and the board sag (a, b, c)."""

    def __init__(self, ms):
        X = np.concatenate([im.points for im in ms.accepted()])[:, :2]
        self.lo, self.span = X.min(axis=0), np.ptp(X, axis=0)

    def points(self, X, c):
        x, y = (2 * (X[:, :2] - self.lo) / self.span - 1).T
        return X + np.outer(c[0] * x * x + c[1] * y * y + c[2] * x * y, [0.0, 0.0, 1.0])

    @staticmethod
    def _poses(v):
        q = v.reshape(-1, 6)
        return np.stack([cv2.Rodrigues(r)[0] for r in q[:, :3]]), q[:, 3:]

    def residuals(self, model, obs, R, t, c):
        r = model.project(transform(R, t, obs.image_index, self.points(obs.points, c))) - obs.pixels
        return np.where(np.isfinite(r), r, 100.0).ravel()

    def fit(self, ms, exclude, name):
        cal = calibrate_parametric(ms, name, exclude=exclude, weighted=False)
        obs = Observations.from_matches(ms, exclude, weighted=False)
        p, K = len(cal.model.params()), len(cal.R)
        v0 = np.r_[cal.model.params(), np.c_[[cv2.Rodrigues(r)[0].ravel() for r in cal.R], cal.t]
                   .ravel(), np.zeros(3)]

        def f(v):
            return self.residuals(cal.model.with_params(v[:p]), obs, *self._poses(v[p:p + 6 * K]),
                                  v[p + 6 * K:])
        v = least_squares(f, v0, method="lm", xtol=1e-12, ftol=1e-12).x
        return cal.model.with_params(v[:p]), v[p + 6 * K:], rms(f(v))

    def test_errors(self, ms, image_id, model, c):
        obs = Observations.from_matches(ms, tuple(i for i in ms.images if i != image_id),
                                        weighted=False)
        R, t = poses_for(model, obs)
        v0 = np.c_[[cv2.Rodrigues(r)[0].ravel() for r in R], t].ravel()
        v = least_squares(lambda v: self.residuals(model, obs, *self._poses(v), c), v0,
                          method="lm", xtol=1e-12, ftol=1e-12).x
        return np.linalg.norm(self.residuals(model, obs, *self._poses(v), c).reshape(-1, 2), axis=1)

    def cv(self, ms, name) -> float:
        ids, e = sorted(ms.images), []
        for f in range(FOLDS):
            test, _ = fold_split(ids, FOLDS, f)
            model, c, _ = self.fit(ms, tuple(test), name)
            e += [self.test_errors(ms, i, model, c) for i in test]
        return float(np.sqrt(np.mean(np.concatenate(e) ** 2)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--models", default="unified,fisheye")
    a = ap.parse_args()
    print("| set | model | detector floor | data floor, degree " + ", ".join(map(str, DEGREES)) +
          " | RMS | CV RMS | − other images' cell mean, " + ", ".join(f"{c}" for c in CELLS) +
          " px cells | − corner displacement | sag: RMS | sag: CV RMS | sag a, b, c (squares) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name in a.sets.split(","):
        ms, _ = detect(name)
        det = detector_floor(ms)
        poly = ", ".join(f"{polynomial_floor(ms, d):.3f}" for d in DEGREES)
        for model in a.models.split(","):
            cal = calibrate_parametric(ms, model, weighted=False)
            obs = Observations.from_matches(ms, weighted=False)
            res = np.concatenate([cal.residuals_px[i][obs.rows[obs.image_index == k]]
                                  for k, i in enumerate(obs.image_ids)])
            cv = cross_validate(ms, model)["cv_rms_px"]
            cells = ", ".join(f"{rms(leave_image_out(res, obs.image_index, (obs.pixels // c) @ [1, 1e4])):.3f}"
                              for c in CELLS)
            board = rms(board_displacement_left(cal, obs, res))
            sag = Sag(ms)
            _, c, sag_rms = sag.fit(ms, (), model)
            print(f"| {name} | {model} | {det:.3f} | {poly} | {rms(res):.4f} | {cv:.4f} | {cells} | "
                  f"{board:.3f} | {sag_rms:.4f} | {sag.cv(ms, model):.4f} | "
                  f"{', '.join(f'{x:+.3f}' for x in c)} |", flush=True)


if __name__ == "__main__":
    main()
