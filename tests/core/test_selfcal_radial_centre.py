"""The distortion-centre search by the transfer score (core/selfcal/radial_centre.py) on
board-like views (core/sim/plane_boards.py): sparse corners on short arcs, noisy, the
search started 40 px from the centre."""
import numpy as np
import pytest

from core.selfcal import RadialOptions, SelfCalibrationError, search_centre
from core.selfcal.radial_centre import transfer_score
from core.sim.plane_boards import arc_spans_deg, board_corners, consecutive_pairs
from core.sim.plane_views import radial_camera

SIZE = (1024, 768)


def _boards(seed, noise, n_views=12):
    cam, fr = radial_camera("fisheye", SIZE, (3.0, -2.0))
    corners = board_corners(cam, fr, n_views, seed=seed, noise_px=noise)
    return fr, corners, consecutive_pairs(corners)


def test_transfer_score_is_zero_at_the_centre_without_noise():
    fr, _, pairs = _boards(0, 0.0, n_views=6)
    at = transfer_score(pairs, fr.centre)
    assert at < 1e-3
    for off in ((10.0, 0.0), (0.0, -10.0)):
        assert transfer_score(pairs, fr.centre + off) > 10 * at + 0.01


@pytest.mark.slow
@pytest.mark.parametrize("seed, noise", [(0, 0.2), (1, 0.35), (2, 0.5)])
def test_default_search_from_40_px_off_on_short_noisy_arcs(seed, noise):
    """The default search (RadialOptions(): the transfer score, its default grid) on 12
    views of a 9 × 6 board (arcs of ≈ 100–200°), noise 0.2–0.5 px per corner: such data
    determine the centre to a few px only (measured errors 1.5–8 px for these seeds and
    noises), so the search must end within 12 px from a start 40 px away, beat its own
    coarse grid, and report a standard error of that size (not the naive 0.1 px of
    independent matches, nor tens of px)."""
    fr, corners, pairs = _boards(seed, noise)
    spans = arc_spans_deg(corners, fr.centre)
    assert spans.min() >= 25 and np.median(spans) <= 200          # short arcs, as real boards
    ang = np.random.default_rng(seed).uniform(0, 2 * np.pi)
    start = fr.centre + 40.0 * np.array([np.cos(ang), np.sin(ang)])
    s = search_centre(pairs, start)
    assert s.refinement is not None and s.converged
    assert np.linalg.norm(s.refinement.centre - fr.centre) < 12.0
    # the refinement is no worse than the grid's best (to 1e-4: it minimises the soft-L1
    # cost, the score is the truncated RMS)
    assert s.scores[-1] <= s.scores[:-1].min() * (1 + 1e-4)
    assert np.all((0.3 < s.centre_sigma) & (s.centre_sigma < 10.0))


def test_centre_sigma_scales_with_the_noise():
    """The centre's standard error is ≈ 0 without noise and grows in proportion to it
    (the sandwich of a least-squares fit: linear in the residuals' size)."""
    sig = {}
    for noise in (0.0, 0.1, 0.3):
        fr, _, pairs = _boards(3, noise, n_views=8)
        s = search_centre(pairs, fr.centre, steps=(24.0,), half_width=1)
        sig[noise] = s.centre_sigma
    assert np.all(sig[0.0] < 0.02 * sig[0.3])
    assert np.all((2.0 < sig[0.3] / sig[0.1]) & (sig[0.3] / sig[0.1] < 4.5))


def test_transfer_score_needs_the_central_model_and_auto_picks_it():
    fr, _, pairs = _boards(0, 0.0, n_views=4)
    with pytest.raises(SelfCalibrationError, match="central"):
        search_centre(pairs, fr.centre, RadialOptions(kind="noncentral", centre_score="transfer"))
    assert RadialOptions().search_score == "transfer"
    assert RadialOptions(kind="noncentral").search_score == "azimuth"
    assert RadialOptions(centre_score="azimuth").search_score == "azimuth"
    with pytest.raises(SelfCalibrationError, match="centre_score"):
        RadialOptions(centre_score="ring")
