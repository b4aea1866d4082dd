"""The Kooijman et al. (2008) bicycle against the numbers its paper prints and against
BicycleParameters' own canonical matrices of its "Silver" file."""

import math
import pathlib
import warnings

import numpy as np
import pytest

import bikejax

SILVER = pathlib.Path(__file__).resolve().parents[1] / "data" / "bicycleparameters" / "SilverBenchmark.txt"


def test_canonical_matrices_reproduce_eq5_to_the_printed_decimals():
    M, C1, K0, K2 = (np.asarray(m) for m in bikejax.canonical(bikejax.kooijman2008()))
    paper = bikejax.KOOIJMAN2008
    for ours, printed in ((M, paper.M), (C1, paper.C1), (9.81 * K0, paper.K0), (K2, paper.K2)):
        np.testing.assert_array_equal(np.round(ours, 5), printed)


def test_critical_speeds_within_the_papers_rounding():
    speeds = bikejax.critical_speeds(bikejax.kooijman2008())
    assert abs(float(speeds.weave) - bikejax.KOOIJMAN2008.weave_speed) < 0.05
    assert abs(float(speeds.capsize) - bikejax.KOOIJMAN2008.capsize_speed) < 0.05


def test_matches_bicycleparameters_canonical_matrices_of_silver():
    io = pytest.importorskip("bicycleparameters.io")
    from bicycleparameters.bicycle import benchmark_par_to_canonical

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # uncertainties: the file's +/-0.0
        silver = io.remove_uncertainties(io.load_parameter_text_file(str(SILVER)))
    silver["lam"] = math.radians(21.0)  # the file rounds the paper's 21 degrees to 0.366519143 rad
    theirs = benchmark_par_to_canonical(silver)
    ours = bikejax.canonical(bikejax.kooijman2008())
    for a, b in zip(ours, theirs):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b, dtype=float), rtol=1e-12, atol=1e-12)


def test_published_numbers_are_read_only():
    with pytest.raises(ValueError):
        bikejax.KOOIJMAN2008.M[0, 0] = 1.0
