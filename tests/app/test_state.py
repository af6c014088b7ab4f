"""The session state without a window: a saved comparison comes back with its
calibrations; a calibration the core cannot read becomes a note, the rest loads."""
from __future__ import annotations

import pytest

pytest.importorskip("pytestqt")

from app.state import SessionState  # noqa: E402
from core.calib.compare import compare_models  # noqa: E402
from core.io.session import SessionError, load_session, save_session  # noqa: E402


def test_a_comparison_round_trips_with_its_calibrations(qtbot, sim_matches, tmp_path):
    ms, _cam = sim_matches
    st = SessionState()
    st.set_matches(ms)
    cmp = compare_models(ms, ("pinhole",), image_size=ms.image_size, cv=False)
    st.set_comparison(cmp, dict(cmp.calibrations))
    st.choose("pinhole")
    folder = st.save(tmp_path / "s.raycal")
    back = SessionState()
    assert back.load(folder) == []
    row, was = back.comparison.rows[0], cmp.rows[0]
    assert [r["model"] for r in back.comparison.rows] == ["pinhole"]
    assert row["rms_px"] == pytest.approx(was["rms_px"], rel=1e-12) and row["n_observations"] == ms.n_observations()
    assert back.comparison.recommended == cmp.recommended
    assert back.comparison.calibrations["pinhole"] is back.calibrations["pinhole"]
    assert back.calibrations["pinhole"].rms_px() == pytest.approx(cmp.calibrations["pinhole"].rms_px(),
                                                                  rel=1e-12)
    assert back.chosen == "pinhole" and not back.dirty


def test_an_unreadable_calibration_is_a_note_and_the_rest_loads(qtbot, sim_matches, tmp_path):
    ms, _cam = sim_matches
    st = SessionState()
    st.set_matches(ms)
    cmp = compare_models(ms, ("pinhole",), image_size=ms.image_size, cv=False)
    st.set_comparison(cmp, dict(cmp.calibrations))
    folder = st.save(tmp_path / "s.raycal")
    s = load_session(folder)
    s.calibrations["pinhole"]["model"]["model"] = "no-such-model"
    save_session(folder, s)
    back = SessionState()
    notes = back.load(folder)
    assert len(notes) == 1 and notes[0].startswith("calibration pinhole not restored")
    assert "no-such-model" in notes[0]
    assert back.calibrations == {} and back.matches.ids() == ms.ids()
    assert [r["model"] for r in back.comparison.rows] == ["pinhole"]  # the figures stay
    with pytest.raises(SessionError, match="use Save As"):
        SessionState().save()
