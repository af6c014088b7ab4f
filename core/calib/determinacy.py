"""What a fitted calibration cannot know: degenerate grid configurations, undetermined
parameters and too little data (docs/algorithms.md §10.4, warnings 1, 2, 6, 14 and 15).

A parametric fit on planar grids is determined only when the grids show the camera
more than one plane orientation (Zhang 2000, §3 and its degenerate configurations):
each plane orientation gives two constraints on the image of the absolute conic, i.e.
on the four projective intrinsics (fx, fy, cx, cy, zero skew). All grids parallel —
which includes a pure translation, coplanar grids and motion within one plane — leave
at least two of them free; only the lens distortion, weakly, ties them down, so the fit
reaches the noise level with a wrong focal length. The rules:

* **configuration** (:func:`plane_configuration`): the fitted grid normals are all within
  ``PARALLEL_DEG`` of their mean → parallel; their planes also within the slab a grid
  tilted by ``PARALLEL_DEG`` sweeps (offsets within extent·sin ``PARALLEL_DEG``) →
  coplanar; all orientations within ``PURE_ROTATION_DEG`` → pure translation (or, when
  coplanar too, in-plane motion);
* **undetermined parameters of the configuration** (:func:`zhang_null_parameters`):
  the null space of Zhang's constraints, stacked over the grids idealised onto their
  common orientation; a parameter is undetermined when that null space loads on it;
* **undetermined parameters of the covariance** (:func:`precision_warning`): a focal
  length with a standard error above ``REL_SE_MAX`` of its value, a principal-point
  coordinate above ``REL_SE_MAX`` of the image size (the 95% interval spans ±20%);
* **redundancy** (:func:`redundancy_warning`): fewer residuals than parameters (the fit
  interpolates the noise), or fewer than two per parameter (the residual RMS
  underestimates the noise by √((n−p)/n) < 0.71).

Synopsis::

    kind = plane_configuration(R, t, points)          # "parallel", "coplanar", ... or None
    warns = parametric_warnings(model, R, t, points, std, n_residuals, n_params)
"""
from __future__ import annotations

import numpy as np

from core.calib.degeneracy import (NULLITY_TOL, PARALLEL_DEG, PURE_ROTATION_DEG,
                                   numerical_nullity)

REL_SE_MAX = 0.1            # relative standard error above which a parameter is undetermined
NULL_LOADING = 1e-3         # null-space loading above which a parameter is free (exact: ~1e-8)
PROJECTIVE = ("fx", "fy", "cx", "cy")

_WHAT = {"parallel": "all {K} grids are parallel (normals within {ang:.2g}° of each other)",
         "pure translation": "the {K} grids differ by a pure translation (parallel, "
                             f"turned by less than {PURE_ROTATION_DEG:g}° about their normal)",
         "coplanar": "all {K} grids lie in one plane (coplanar poses)",
         "in-plane motion": "the {K} grids only translate within one plane (in-plane motion)"}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _common_normal(R: np.ndarray) -> tuple[np.ndarray, float]:
    """(mean grid normal (3,), largest angle (deg) of a normal from it)."""
    n = R[:, :, 2] * np.sign(R[:, :, 2] @ R[0, :, 2])[:, None]
    m = _unit(n.sum(axis=0))
    return m, float(np.degrees(np.arccos(np.clip(n @ m, -1.0, 1.0))).max())


def _inplane_angles(R: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(K,) degrees: each grid's rotation about the common normal m relative to grid 0."""
    u = R[:, :, 0] - np.outer(R[:, :, 0] @ m, m)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return np.degrees(np.arctan2(np.cross(u[0], u) @ m, u @ u[0]))


def plane_configuration(R: np.ndarray, t: np.ndarray, points: np.ndarray) -> str | None:
    """The degenerate configuration of planar grids at poses R (K, 3, 3), t (K, 3)
    (``X = R Q + t``), target points (N, 3) with Z = 0: "in-plane motion", "coplanar",
    "pure translation", "parallel" or None (module docstring).

    Coplanar and pure translation are judged scale-free, as the focal-length ambiguity
    leaves them: the grid planes' distances from the camera centre agree within
    sin ``PARALLEL_DEG`` of their mean; the rotations about the common normal agree
    within ``PURE_ROTATION_DEG``."""
    if len(R) < 2:
        return None
    m, ang = _common_normal(R)
    if ang >= PARALLEL_DEG:
        return None
    centres = np.einsum("kij,j->ki", R, np.asarray(points, float).mean(axis=0)) + t
    d = centres @ m
    coplanar = float(np.ptp(d)) <= np.sin(np.radians(PARALLEL_DEG)) * abs(float(d.mean()))
    same = float(np.abs(_inplane_angles(R, m)).max()) < PURE_ROTATION_DEG
    if coplanar:
        return "in-plane motion" if same else "coplanar"
    return "pure translation" if same else "parallel"


def _k_matrix(p) -> np.ndarray:
    fx, fy, cx, cy = p
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def zhang_constraints(p, R: np.ndarray, p_true) -> np.ndarray:
    """(2K,) Zhang's constraints h1ᵀωh2, h1ᵀωh1 − h2ᵀωh2 of grids R (K, 3, 3) imaged by
    intrinsics ``p_true`` (fx, fy, cx, cy), with ω of intrinsics ``p``: zero at p = p_true."""
    Ki = np.linalg.inv(_k_matrix(p))
    W = Ki.T @ Ki
    H = np.einsum("ij,kjl->kil", _k_matrix(p_true), R[:, :, :2])     # (K, 3, 2): h1, h2
    h1, h2 = H[:, :, 0], H[:, :, 1]
    q = lambda a, b: np.einsum("ki,ij,kj->k", a, W, b)  # noqa: E731
    return np.column_stack([q(h1, h2), q(h1, h1) - q(h2, h2)]).ravel()


def zhang_null_parameters(p, R: np.ndarray, idealise: bool = True
                          ) -> tuple[tuple[int, ...], int]:
    """(indices into (fx, fy, cx, cy) left free, nullity) by grids of orientations R
    (K, 3, 3) seen with intrinsics p (4,); ``idealise``: first turn every grid onto
    the common normal (the exact parallel configuration the fitted one is near)."""
    Ri = np.asarray(R, float)
    if idealise:
        m, _ = _common_normal(Ri)
        r1 = Ri[:, :, 0] - np.outer(Ri[:, :, 0] @ m, m)
        r1 /= np.linalg.norm(r1, axis=1, keepdims=True)
        Ri = np.stack([r1, np.cross(m, r1), np.broadcast_to(m, r1.shape)], axis=2)
    p = np.asarray(p, float)
    f = float(np.mean(np.abs(p[:2])))
    G = np.empty((2 * len(R), 4))
    for i in range(4):                      # central differences, in units of the focal
        d = np.zeros(4)
        d[i] = 1e-5 * f
        G[:, i] = (zhang_constraints(p + d, Ri, p) - zhang_constraints(p - d, Ri, p)) / 2e-5
    _, s, Vt = np.linalg.svd(G, full_matrices=True)
    s = np.concatenate([s, np.zeros(4 - s.size)])
    nullity, _ = numerical_nullity(s, NULLITY_TOL)
    if nullity == 0:
        return (), 0
    loading = np.linalg.norm(Vt[4 - nullity:], axis=0)
    return tuple(int(i) for i in np.flatnonzero(loading > NULL_LOADING)), nullity


def _fmt_std(name: str, value: float, std: float) -> str:
    if name.startswith("f"):
        return f"{name} ±{std / abs(value):.0%}" if value else f"{name} ±{std:.3g}"
    return f"{name} ±{std:.3g} px"


def configuration_warning(model, R, t, points, std) -> str | None:
    """The warning of a degenerate plane configuration of a fit (None when there is none),
    naming the projective intrinsics it leaves free with their standard errors."""
    kind = plane_configuration(R, t, points)
    if kind is None:
        return None
    names = tuple(model.param_names)
    what = _WHAT[kind].format(K=len(R), ang=_common_normal(R)[1])
    if not all(n in names for n in PROJECTIVE):
        return f"{what}: the intrinsics are not determined; add grids tilted differently"
    idx = [names.index(n) for n in PROJECTIVE]
    p = np.asarray(model.params(), float)[idx]
    free, nullity = zhang_null_parameters(p, R)
    free_s = ", ".join(_fmt_std(PROJECTIVE[i], p[i], std[idx[i]]) for i in free) or "none"
    return (f"degenerate configuration: {what}: one plane orientation gives Zhang's two "
            f"constraints on fx, fy, cx, cy ({nullity} left free); not determined "
            f"(only the lens distortion constrains them, weakly): {free_s} — add grids "
            "tilted differently (docs/algorithms.md §10.4)")


def precision_warning(model, std, image_size) -> str | None:
    """Focal lengths with a standard error above REL_SE_MAX of their value, principal-point
    coordinates above REL_SE_MAX of the image size (None when there are none)."""
    names, p = tuple(model.param_names), np.asarray(model.params(), float)
    w, h = image_size
    bad = []
    for i, n in enumerate(names):
        scale = {"fx": abs(p[i]), "fy": abs(p[i]), "cx": w, "cy": h}.get(n)
        if scale and std[i] > REL_SE_MAX * scale:
            bad.append(_fmt_std(n, p[i], std[i]))
    if not bad:
        return None
    return (f"parameters not determined by the data (standard error above {REL_SE_MAX:.0%} "
            f"of the focal length or image size): {', '.join(bad)}")


def redundancy_warning(n_residuals: int, n_params: int, what: str = "") -> str | None:
    """Too few residuals per parameter (module docstring), or None. n_residuals: the
    independent measured numbers (2 per observed point)."""
    pre = f"{what}: " if what else ""
    if n_residuals < n_params:
        return (f"{pre}too few observations per parameter: {n_params} parameters for "
                f"{n_residuals} measured coordinates, more unknowns than data: the fit is not "
                "determined and its residual RMS says nothing about its accuracy")
    if n_residuals < 2 * n_params:
        f = np.sqrt((n_residuals - n_params) / n_residuals)
        return (f"{pre}too few observations per parameter: fewer than two measured "
                f"coordinates per parameter ({n_residuals} for {n_params}): "
                f"the residual RMS underestimates the noise (by ×{f:.2f})")
    return None


def parametric_warnings(model, R, t, points, std, image_size, n_residuals: int,
                        n_params: int) -> list[str]:
    """Every warning of this module for a parametric fit (planar targets: Z = 0)."""
    out = []
    if np.allclose(np.asarray(points)[:, 2], 0.0):
        out.append(configuration_warning(model, R, t, points, std))
    out.append(precision_warning(model, std, image_size))
    out.append(redundancy_warning(n_residuals, n_params))
    return [w for w in out if w]
