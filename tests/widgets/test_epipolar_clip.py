"""Epipolar curves drawn in a para image are clipped to its mirror rim: the runs of a
polyline inside the disc are kept, everything outside is dropped."""
from __future__ import annotations

import numpy as np

from widgets.epipolar_view import clip_to_disc


def test_a_line_through_the_disc_keeps_its_chord():
    u = np.linspace(-200.0, 600.0, 801)  # 1 px steps
    line = np.column_stack([u, np.full_like(u, 300.0)])
    [chord] = clip_to_disc([line], (200.0, 300.0), 150.0)
    assert chord[0, 0] == 50.0 and chord[-1, 0] == 350.0 and (chord[:, 1] == 300.0).all()


def test_a_circle_crossing_the_rim_twice_keeps_two_arcs_and_outside_curves_vanish():
    t = np.linspace(np.pi, 3 * np.pi, 721)  # 0.5° steps, starting inside the disc
    # a circle of radius 100 about (100, 0) is inside the radius-100 disc about the origin
    # where cos t ≤ −1/2: the first and the last 60° of this sampling
    circle = np.column_stack([100 + 100 * np.cos(t), 100 * np.sin(t)])
    arcs = clip_to_disc([circle], (0.0, 0.0), 100.0)
    assert len(arcs) == 2 and all(119 <= len(a) <= 121 for a in arcs)
    for a in arcs:
        assert (np.hypot(a[:, 0], a[:, 1]) <= 100.0).all()
    far = np.array([[500.0, 500.0], [600.0, 500.0]])
    assert clip_to_disc([far, far[:1]], (0.0, 0.0), 100.0) == []
