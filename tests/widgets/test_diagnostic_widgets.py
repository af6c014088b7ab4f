"""The diagnostic views' widgets: the per-image chart's threshold and click mapping, the
image map's legend, the parameter table's texts."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pytestqt")

from widgets.error_chart import EXCLUDED, OVER, ErrorChart  # noqa: E402
from widgets.image_map import ImageMap  # noqa: E402
from widgets.parameter_table import ParameterTable  # noqa: E402


def test_error_chart_threshold_colours_and_emits(qtbot):
    c = ErrorChart()
    qtbot.addWidget(c)
    c.set_errors(["a", "b", "c", "d"], [0.2, 0.9, 0.4, 1.5], excluded={"d"}, threshold=0.5)
    assert c.above() == ["b"]                       # d is rejected already
    with qtbot.waitSignal(c.threshold_changed) as sig:
        c.set_threshold(0.3)
    assert sig.args == [0.3] and c.above() == ["b", "c"]
    bars = [it for it in c.getPlotItem().items if hasattr(it, "opts") and "brushes" in it.opts][0]
    colours = [b.color().getRgb()[:3] for b in bars.opts["brushes"]]
    assert colours[1] == OVER and colours[3] == EXCLUDED
    assert c.bar_at(2.1) == "c" and c.bar_at(2.5) is None and c.bar_at(7) is None


def test_image_map_legend_reads_the_values_unscaled(qtbot):
    m = ImageMap("t")
    qtbot.addWidget(m)
    m.set_sensor((640, 480))
    v = np.array([[0.1, np.nan], [0.3, 0.5]])
    m.set_map(v, np.array([0, 320, 640.0]), np.array([0, 240, 480.0]), "px", vmax=0.5)
    assert m.bar.levels() == (0.0, 0.5)
    r = m.image.mapRectToParent(m.image.boundingRect())       # cells of 320 x 240 px
    assert (r.left(), r.top(), r.width(), r.height()) == pytest.approx((0, 0, 640, 480))
    m.set_map(v, np.array([-0.5, 49.5, 52.5]), np.array([-0.5, 49.5, 60.5]), "px")
    r = m.image.mapRectToParent(m.image.boundingRect())       # a cut last cell drawn whole
    assert (r.left(), r.width(), r.height()) == pytest.approx((-0.5, 100, 100))
    assert m.bar.axis.autoSIPrefixScale == 1.0
    m.set_note("warn")
    assert not m.note.isHidden()
    m.clear()
    assert m.note.isHidden() and m.values.size == 0


def test_parameter_table_texts(qtbot):
    t = ParameterTable()
    qtbot.addWidget(t)
    t.set_rows([("fx", 290.0512, 0.4123, "px"), ("k1", -0.0305, float("nan"), "")])
    assert [t.cell_text(0, j) for j in range(4)] == ["fx", "290.051", "± 0.4123", "px"]
    assert t.cell_text(1, 2) == "—"
