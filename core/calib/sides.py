"""Sides and mirror of a generic calibration on planar grids.

References: docs/algorithms.md §1, §3.3 step 5, §13 row 7.

Mirror convention: the camera is on the +z side of the reference grid, or on its −z
side with ``mirror=True`` — the whole solution reflected through the reference grid's
plane z = 0 by M = diag(1, 1, −1): R → M R M, t → M t, rays, centre and axis → M (·);
the reference pose stays (I, 0).

Manual side flips (central chaining): a flipped grid takes the other solution after
the automatic "same half-ray" choice — its pose reflected through the centre O,
R' = R·diag(−1, −1, 1), t' = 2O − t, so each of its points moves to the other half-ray
of its pixel's line. Flipping the reference grid is flipping every other grid (the
reference stays the frame).

Synopsis::

    flip_set = side_flip_set(ch, ref, flips, mirror, known_ids)   # grid indices
    flip_sides(ch, [k], log=True)
    apply_mirror(ch)
"""
from __future__ import annotations

import numpy as np

from core.calib.chain_state import ChainState
from core.calib.errors import CalibrationError
from core.calib.linear_base import MIRROR, MIRROR_NOTE, mirror_poses

SIDE_FLIP = np.diag([-1.0, -1.0, 1.0])   # R·SIDE_FLIP: a planar grid point-reflected through 0
MIRROR_NOTE_NEG = ("planar grids only: mirror ambiguity resolved by the convention "
                   "'camera on the -z side of grid 0' (mirror option)")


def side_flip_set(ch: ChainState, ref: int, flips, mirror: bool, known_ids) -> set[int]:
    """Grid indices to flip, from the user's ``flips`` (image ids; flipping the reference
    flips every other grid); notes ``flips_requested``. Raises CalibrationError for
    unknown ids, or flips / mirror on a 3D target."""
    flip_ids = {str(f) for f in flips}
    unknown = flip_ids - set(known_ids)
    if unknown:
        raise CalibrationError(f"cannot flip unknown image(s): {', '.join(sorted(unknown))}")
    if flip_ids and not ch.planar:
        raise CalibrationError("side flips apply to planar grids only: a 3D target has no "
                               "per-grid side ambiguity")
    if mirror and not ch.planar:
        raise CalibrationError("the mirror option applies to planar grids only: a 3D target "
                               "has no mirror ambiguity")
    ids = ch.ids
    ch.notes["flips_requested"] = tuple(sorted(flip_ids & set(ids)))
    return {k for k in range(len(ids))
            if k != ref and ((ids[k] in flip_ids) != (ids[ref] in flip_ids))}


def flip_sides(ch: ChainState, grids, log: bool = False) -> str:
    """Reflect the poses of ``grids`` (indices) through the centre (the other half-ray
    solution): R' = R·SIDE_FLIP, t' = 2O − t (the rays are not refit). With ``log``, the
    grids are added to ``ch.flipped``. Returns the step-message suffix ("" if none)."""
    if not grids:
        return ""
    O = np.asarray(ch.center, float)
    for k in grids:
        ch.R[k] = ch.R[k] @ SIDE_FLIP
        ch.t[k] = 2.0 * O - ch.t[k]
    if not log:
        return ""
    names = [str(ch.table.image_ids[k]) for k in grids]
    ch.flipped += names
    return f"; side flipped by the user: {', '.join(names)}"


def on_automatic_side(ch: ChainState, k: int, flip_set) -> bool:
    """Is the just-posed grid k on the half-rays of the other posed grids, the flipped
    ones taken back to their automatic side (the same-half-ray rule, algorithms.md §3.3 step 5)?"""
    O = np.asarray(ch.center, float)
    seen = ch.seen()
    p = np.flatnonzero(seen[k] & ch.has_ray())
    toward = np.zeros((len(p), 3))
    for j in ch.posed:
        m = seen[j, p]
        if j == k or not m.any():
            continue
        y = ch.table.Q[j, p[m]] @ ch.R[j].T + ch.t[j] - O
        toward[m] += -y if j in flip_set else y
    y = ch.table.Q[k, p] @ ch.R[k].T + ch.t[k] - O
    return float(np.einsum("ij,ij->", y, toward)) >= 0.0


def mirror_state(ch: ChainState):
    """Reflect the whole solution through the reference grid's plane z = 0:
    R → M R M, t → M t, rays, centre and axis → M (·)."""
    ch.R, ch.t = mirror_poses(ch.R, ch.t)
    ch.origins = ch.origins @ MIRROR
    ch.directions = ch.directions @ MIRROR
    if ch.center is not None:
        ch.center = np.asarray(ch.center, float) @ MIRROR
    if ch.axis is not None:
        ch.axis = (ch.axis[0] @ MIRROR, ch.axis[1] @ MIRROR)


def apply_mirror(ch: ChainState):
    """The user's mirror option: the solution mirrored, the convention's warning turned."""
    mirror_state(ch)
    ch.warnings[:] = [MIRROR_NOTE_NEG if w == MIRROR_NOTE else w for w in ch.warnings]
    if MIRROR_NOTE_NEG not in ch.warnings:
        ch.warnings.append(MIRROR_NOTE_NEG)
