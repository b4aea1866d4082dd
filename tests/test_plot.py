import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest

import bikejax


def test_stability_map_marks_the_stable_band():
    fig, ax = bikejax.plot.stability_map(bikejax.benchmark(), np.linspace(0, 10, 101))
    weave, capsize = (float(x) for x in bikejax.critical_speeds(bikejax.benchmark()))
    spans = [p for p in ax.patches if p.get_label() == "self-stable"]
    assert len(spans) == 1
    x0, x1 = spans[0].get_x(), spans[0].get_x() + spans[0].get_width()
    assert x0 == pytest.approx(weave) and x1 == pytest.approx(capsize)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"weave", "capsize", "castor", "self-stable"} <= set(legend)
    plt.close(fig)


def test_stability_map_overlays_a_second_model():
    bike = bikejax.benchmark()
    fig, ax = bikejax.plot.stability_map(bike, compare=bikejax.riderless(), labels=("rider", "riderless"))
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "weave (rider)" in legend and "weave (riderless)" in legend
    plt.close(fig)
