"""`fit` recovers known parameters from synthetic measurements of a perturbed bicycle."""

import numpy as np
import pytest

import bikejax

FREE = ("xB", "zB", "IBxx")
SPEEDS = np.linspace(2.0, 8.0, 13)
SIGMA = 0.02  # [1/s] standard deviation of the measurement noise
TRIALS = 100


@pytest.fixture(scope="module")
def truth():
    return bikejax.kooijman2008()


@pytest.fixture(scope="module")
def fits(truth):
    """One batched fit (one compile): member 0 noise-free, then TRIALS noisy measurement
    sets; a few entries missing (NaN) in every member."""
    roots = np.asarray(bikejax.eigenvalues(truth, SPEEDS))
    rng = np.random.default_rng(1)
    noise = SIGMA * rng.standard_normal((3, TRIALS + 1, SPEEDS.size))
    noise[:, 0] = 0.0
    weave = roots[:, 0] + noise[0] + 1j * noise[1]
    capsize = roots[:, 2].real + noise[2]
    weave[:, 3] = complex(np.nan, weave[0, 3].imag)  # a real part missing, the imaginary part kept
    capsize[:, [0, 7]] = np.nan
    start = truth.replace(xB=0.35, zB=-0.60, IBxx=0.90)
    return bikejax.fit(
        start, SPEEDS, {"weave": weave, "capsize": capsize}, free=FREE,
        weights={"weave": 1 / SIGMA, "capsize": 1 / SIGMA},
    )  # fmt: skip


@pytest.mark.slow
def test_noise_free_measurements_give_the_parameters_back(fits, truth):
    expected = np.array([float(getattr(truth, n)) for n in FREE])
    assert fits.names == FREE
    assert bool(fits.converged[0])
    np.testing.assert_allclose(fits.values[0], expected, rtol=0, atol=1e-8)
    assert int(fits.measurements[0]) == 3 * SPEEDS.size - 3
    assert np.isnan(fits.residuals["capsize"][0, 0]) and abs(fits.residuals["weave"][0, 5]) < 1e-9
    assert float(fits.bike.xB[0]) == pytest.approx(expected[0], abs=1e-8)


@pytest.mark.slow
def test_noisy_fits_fall_within_their_standard_errors(fits, truth):
    expected = np.array([float(getattr(truth, n)) for n in FREE])
    values, errors = np.asarray(fits.values[1:]), np.asarray(fits.standard_errors[1:])
    assert np.all(fits.converged[1:])
    # 2 standard errors: the 95 % interval of the Gauss-Newton covariance, for >= 90 % of 300 estimates
    within = np.abs(values - expected) <= 2 * errors
    assert within.mean() >= 0.90, within.mean(0)
    # the errors are the spread of the estimates (within the sampling error of 100 trials)
    np.testing.assert_allclose(values.std(0), errors.mean(0), rtol=0.3)
    np.testing.assert_allclose(np.diagonal(fits.correlation[1:], axis1=1, axis2=2), 1.0, atol=1e-12)


def test_critical_speeds_alone_fix_two_parameters_and_bounds_hold(truth):
    target = bikejax.critical_speeds(truth)
    measured = {"weave": float(target.weave), "capsize": float(target.capsize)}
    start = truth.replace(xB=0.30, zB=-0.66)
    result = bikejax.fit(start, critical_speeds=measured, free=["xB", "zB"])
    np.testing.assert_allclose(result.values, [0.32, -0.627], atol=1e-8)
    assert float(result.cost) < 1e-20
    bounded = bikejax.fit(start, critical_speeds=measured, free=["xB", "zB"], bounds={"zB": (-0.70, -0.64)})
    assert -0.70 <= float(bounded.values[1]) <= -0.64
    assert float(bounded.values[1]) == pytest.approx(-0.64)  # the best fit within the bounds lies on one


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(free=[]), "free must be a non-empty list"),
        (dict(free=["nope"]), "unknown Benchmark parameter"),
        (dict(free=["xB", "xB"]), "twice"),
        (dict(free=["xB"], eigenvalues={"wobble": [1.0]}), "keys must be among"),
        (dict(free=["xB"], eigenvalues={"capsize": [1.0, 2.0]}), "the speeds' length 1"),
        (dict(free=["xB"], eigenvalues={"capsize": [1j]}), "must be real"),
        (dict(free=["xB"], eigenvalues={"capsize": [1.0]}, weights={"weave": 1.0}), "no measurement"),
        (dict(free=["xB"], eigenvalues={"capsize": [1.0]}, weights={"capsize": -1.0}), "must be > 0"),
        (dict(free=["xB"], eigenvalues={"capsize": [1.0]}, bounds={"xB": (0.5, 0.9)}), "within its bounds"),
        (dict(free=["xB", "zB"], eigenvalues={"capsize": [1.0]}), "1 measurements for 2 free"),
        (dict(free=["xB"], eigenvalues={"capsize": [1.0]}, bounds={"xB": ("a", 1.0)}), "must be a real number"),
        (dict(free=["xB"], eigenvalues={"capsize": [1.0]}, bounds={"zB": (0.0, 1.0)}), "not free"),
        (dict(free=["xB"]), "give eigenvalues, critical_speeds or both"),
        (dict(free=["xB"], critical_speeds={"castor": 1.0}), "'weave' or 'capsize'"),
    ],
)
def test_bad_arguments_are_named(kwargs, match):
    speeds = [3.0] if "eigenvalues" in kwargs else None
    with pytest.raises((ValueError, bikejax.InvalidParameterError), match=match):
        bikejax.fit(bikejax.kooijman2008(), speeds, **kwargs)


def test_iterates_stay_physical_when_the_data_ask_for_more(truth):
    # no positive rear-frame mass gives a weave speed of 1 m/s: the fit drives mB towards 0 but stays valid
    result = bikejax.fit(truth, critical_speeds={"weave": 1.0}, free=["mB"])
    assert 0.0 < float(result.values[0]) < 1e-3
    assert bool(result.bike.valid())
    assert float(result.cost) > 0.5  # the misfit that remains
