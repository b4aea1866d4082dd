"""Every measured bicycle of the BicycleParameters fixtures, with its riders, in one batched call."""

import pathlib

import numpy as np
import pytest

import bikejax
from bikejax._parameters.io import read_values

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "bicycleparameters"


@pytest.fixture(scope="module")
def bikes():
    return bikejax.measured_bicycles(DATA)


def test_every_bicycle_and_every_seated_rider(bikes):
    # the 12 complete bicycles (Tms, with massless wheels, is not one) and Jason on three of them
    assert len(bikes) == 15
    assert {"Browser + Jason", "Rigid + Jason", "Balanceassistv1 + Jason", "Silver", "Benchmark"} <= set(bikes)


def test_rider_lumped_as_bicycleparameters_does(bikes):
    inertia = pytest.importorskip("bicycleparameters.inertia")
    browser = bikes["Browser"]
    rider = read_values(DATA / "JasonBrowserBenchmark.txt")
    ours = bikejax.with_rider(browser, rider)
    theirs = inertia.combine_bike_rider(dict(browser.to_dict()), dict(rider))
    for name in ("mB", "xB", "zB", "IBxx", "IByy", "IBzz", "IBxz"):
        assert float(getattr(ours, name)) == pytest.approx(float(theirs[name]), rel=1e-12), name


def test_one_batched_call_gives_each_bicycles_speeds(bikes):
    table = bikejax.measured_speeds(bikes)
    assert table.names == tuple(bikes)
    for name, weave, capsize in zip(table.names, table.weave, table.capsize):
        expected = bikejax.critical_speeds(bikes[name])
        np.testing.assert_allclose([weave, capsize], [float(expected.weave), float(expected.capsize)], rtol=1e-12)
    silver = table.names.index("Silver")
    assert table.weave[silver] == pytest.approx(float(bikejax.critical_speeds(bikejax.kooijman2008()).weave))
    assert len(table.rows()) == len(bikes)


def test_a_rider_raises_both_speeds_of_the_browser(bikes):
    table = dict(zip(bikejax.measured_speeds(bikes).names, bikejax.measured_speeds(bikes).rows()))
    assert table["Browser + Jason"]["weave_speed"] > table["Browser"]["weave_speed"]
    assert table["Browser + Jason"]["capsize_speed"] > table["Browser"]["capsize_speed"]


def test_bad_arguments_are_named(tmp_path):
    with pytest.raises(NotADirectoryError, match="measured_bicycles"):
        bikejax.measured_bicycles(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no \\*Benchmark.txt bicycle"):
        bikejax.measured_bicycles(tmp_path)
    with pytest.raises(bikejax.InvalidParameterError, match="lacks IBxz"):
        bikejax.with_rider(bikejax.benchmark(), {"mB": 1.0, "xB": 0, "zB": -1, "IBxx": 1, "IByy": 1, "IBzz": 1})
    with pytest.raises(ValueError, match="at least one"):
        bikejax.measured_speeds({})
